//! Coarse-to-fine Q-Network (Seo, Uruç and James, "Continuous Control with Coarse-to-fine
//! Reinforcement Learning", CoRL 2024) with a DecQN setting (Seyde et al., "Solving Continuous
//! Control via Q-learning", ICLR 2023), on the shared off-policy loop of [`crate::agent::off_policy`].
//!
//! Actions. Each of the D action dimensions is split into `bins` equal intervals of [-1, 1]; at
//! level l the network picks one interval per dimension and level l + 1 splits that interval
//! again (`levels` zoom levels). The action is the centre of the last interval. `bin_values:
//! grid` (one level only) instead maps bin b to -1 + 2 b / (bins - 1): two bins are DecQN's
//! bang-bang {-1, 1}.
//!
//! Network. One MLP on x ++ prev ++ onehot(l), where x is observation ++ desired goal and prev
//! the centre of the level's interval, with LayerNorm and SiLU after each hidden layer, outputs
//! Q_{l,d}(s, b) for every dimension d and bin b (orthogonal init, zero head, as the reference
//! `younggyoseo/CQN-AS` `dmc_src/cqn_state.py`). Dueling: Q = V_d + A_{d,b} - mean_b A_{d,b}.
//! The passes are hand-written (`passes.rs`: products into reused buffers, LayerNorm and the
//! activation in one `simd` pass each way), and the update computes the loss's gradient in
//! closed form; no autograd graph is built.
//! The greedy action takes, level by level, the best bin of every dimension.
//!
//! Targets (a' the greedy action at s' of the online net when `double_q`, else of the target
//! net; m the steps of an n-step return, see [`crate::buffer::ReplayBuffer::sample_n_step_into`]):
//! - `aggregation: cqn` (CQN): every level and dimension bootstraps on its own,
//!   y_{l,d} = R + gamma^m (1 - done) Q'_{l,d}(s', a'_{l,d}), loss mean over l, d.
//! - `aggregation: mean` (DecQN): Q_l(s, a) = mean_d Q_{l,d}(s, a_{l,d}),
//!   y_l = R + gamma^m (1 - done) mean_d Q'_{l,d}(s', a'_{l,d}), loss mean over l.
//!
//! Loss MSE or Huber, IS-weighted per transition with PER; PER's |TD error| is the mean over
//! levels and dimensions of |Q - y|. AdamW; targets move by Polyak averaging with `tau` every
//! `target_update_every` gradient steps (tau 1: a hard copy). Exploration: uniform random
//! actions for the first `learning_starts` env steps, then the greedy action plus N(0, std^2)
//! (CQN) or, per dimension with probability epsilon, a uniform random value (DecQN); the
//! executed action is snapped to its bin (as the reference does), so replayed actions encode
//! back to the bins that produced them.

mod config;
mod descent;
mod learner;
mod network;
mod passes;
mod td;

pub use config::{
    Activation, Aggregation, BinValues, CqnConfig, Exploration, Loss, Preset, DEFAULT_CAPACITY,
};
pub use learner::Cqn;
pub use network::Bins;

use crate::agent::hyperparameters::HyperError;
use crate::agent::off_policy::{
    parse_off_policy, resolve_off_policy, OffPolicyAgent, UpdateSchedule,
};
use crate::agent::Registered;
use crate::agent::{Agent, BuildContext, RunLength};
use config::with_preset;

pub const REGISTERED: Registered = Registered {
    name: "cqn",
    resolve,
    build,
};

fn resolve(value: &serde_yaml::Value, run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    resolve_off_policy::<CqnConfig>(&with_preset(value)?, run, DEFAULT_CAPACITY)
}

fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let (cfg, sections) =
        parse_off_policy::<CqnConfig>(&with_preset(value)?, ctx.run_length(), DEFAULT_CAPACITY)?;
    let schedule = UpdateSchedule {
        batch_size: cfg.batch_size,
        learning_starts: cfg.learning_starts,
        updates_per_episode: 0,
        train_freq: cfg.train_freq,
        gradient_steps: cfg.gradient_steps,
    };
    let (n_step, gamma) = (cfg.n_step, cfg.gamma);
    let learner = Cqn::new(cfg, ctx.dims.obs, ctx.dims.goal, ctx.dims.action, ctx.seed)
        .map_err(|e| e.within("hyperparameters"))?;
    Ok(Box::new(
        OffPolicyAgent::new("cqn", learner, &sections, schedule, ctx)?.with_n_step(n_step, gamma),
    ))
}
