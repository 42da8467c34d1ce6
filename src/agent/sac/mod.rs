//! SAC (Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", 2018) with
//! stable-baselines3's defaults, on the shared off-policy loop (buffer, HER, PER,
//! normalisation) of [`crate::agent::off_policy`].
//!
//! Actor: an MLP trunk (ReLU after every hidden layer) with a mean and a log-std head,
//! log-std clamped to [-20, 2], a = tanh(u), u ~ N(mean, std^2); the greedy action is
//! tanh(mean). `n_critics` Q-networks on s ++ a with Polyak-averaged targets. Per update, as
//! SB3 orders it: (1) a ~ pi(s) with log-density; (2) with a learned coefficient,
//! log alpha descends -(log alpha (log pi + target_entropy)) (target entropy -dim(A));
//! (3) y = r + gamma (1 - done) (min_i Q'_i(s', a') - alpha log pi(a'|s')), a' ~ pi(s');
//! critic loss 0.5 sum_i MSE(Q_i, y); (4) actor loss mean(alpha log pi(a|s) - min_i Q_i(s, a));
//! (5) targets move by `tau` every `target_update_interval` updates. Uniform random actions
//! for the first `learning_starts` env steps (SB3). Every random draw comes from the learner's
//! own streams.

mod config;
mod learner;

pub use config::{Auto, AutoOr, SacConfig, DEFAULT_CAPACITY};
pub use learner::{Sac, SacUpdateInfo};

use crate::agent::hyperparameters::HyperError;
use crate::agent::off_policy::{
    parse_off_policy, resolve_off_policy, OffPolicyAgent, UpdateSchedule,
};
use crate::agent::Registered;
use crate::agent::{Agent, BuildContext, RunLength};

pub const REGISTERED: Registered = Registered {
    name: "sac",
    resolve,
    build,
};

fn resolve(value: &serde_yaml::Value, run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    resolve_off_policy::<SacConfig>(value, run, DEFAULT_CAPACITY)
}

fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let (cfg, sections) = parse_off_policy::<SacConfig>(value, ctx.run_length(), DEFAULT_CAPACITY)?;
    let schedule = UpdateSchedule {
        batch_size: cfg.batch_size,
        learning_starts: cfg.learning_starts,
        updates_per_episode: 0,
        train_freq: cfg.train_freq,
        gradient_steps: cfg.gradient_steps,
    };
    let learner = Sac::new(cfg, ctx.dims.obs, ctx.dims.goal, ctx.dims.action, ctx.seed)
        .map_err(|e| e.within("hyperparameters"))?;
    Ok(Box::new(OffPolicyAgent::new(
        "sac", learner, &sections, schedule, ctx,
    )?))
}
