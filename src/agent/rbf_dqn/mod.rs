//! RBF-DQN (Asadi et al., "Deep Radial-Basis Value Functions for Continuous Control", 2021).
//!
//! Q(s, a) = sum_i softmax_i(-beta ||a - a_i(s)||) v_i(s) with separate value and centroid
//! location networks on the input s = observation ++ desired goal. The greedy action is the
//! best centroid, found with the fused kernel of [`crate::agent::nn::rbf_kernel`]; the target is
//! y = r + gamma (1 - done) max_j Q_target(s', a_j) over the target net's own centroids.
//! MSE loss (or Huber; either IS-weighted when the batch carries PER weights), RMSprop with one learning rate per
//! head, Polyak target updates after every step, dropout on the location head in training only.
//! Every random draw (init, dropout masks, exploration) comes from the learner's own streams.
//!
//! On the shared off-policy loop (buffer, HER, PER, normalisation), updated after every episode.

mod config;
mod fused;
pub mod head;
mod learner;

pub use config::{Exploration, OptimizerKind, RbfDqnConfig, TdLoss, DEFAULT_CAPACITY};
pub use fused::FusedRmsProp;
pub use learner::{RbfDqn, UpdateOutput};

use crate::agent::hyperparameters::HyperError;
use crate::agent::off_policy::{
    parse_off_policy, resolve_off_policy, OffPolicyAgent, UpdateSchedule,
};
use crate::agent::Registered;
use crate::agent::{Agent, BuildContext, RunLength};

pub const REGISTERED: Registered = Registered {
    name: "rbf_dqn",
    resolve,
    build,
};

fn resolve(value: &serde_yaml::Value, run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    resolve_off_policy::<RbfDqnConfig>(value, run, DEFAULT_CAPACITY)
}

fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let (cfg, sections) =
        parse_off_policy::<RbfDqnConfig>(value, ctx.run_length(), DEFAULT_CAPACITY)?;
    let schedule = UpdateSchedule {
        batch_size: cfg.batch_size,
        learning_starts: cfg.learning_starts,
        updates_per_episode: cfg.updates_per_episode,
        train_freq: 0,
        gradient_steps: 0,
    };
    let learner = RbfDqn::new(cfg, ctx.dims.obs, ctx.dims.goal, ctx.dims.action, ctx.seed)
        .map_err(|e| e.within("hyperparameters"))?;
    Ok(Box::new(OffPolicyAgent::new(
        "rbf_dqn", learner, &sections, schedule, ctx,
    )?))
}
