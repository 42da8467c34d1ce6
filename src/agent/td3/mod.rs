//! TD3 (Fujimoto et al., "Addressing Function Approximation Error in Actor-Critic Methods",
//! 2018) with stable-baselines3's defaults, on the shared off-policy loop (buffer, HER, PER,
//! normalisation) of [`crate::agent::off_policy`].
//!
//! Deterministic actor pi(s) = tanh(MLP(s)) and `n_critics` Q-networks on s ++ a, all on the
//! input s = observation ++ desired goal. Target: y = r + gamma (1 - done) min_i Q'_i(s', a'),
//! with target policy smoothing a' = clip(pi'(s') + clip(N(0, 0.2^2), -0.5, 0.5), -1, 1).
//! Critic loss: the sum over critics of their MSE (IS-weighted with PER weights). Every
//! `policy_delay`-th update the actor ascends Q_1(s, pi(s)) and all targets move by Polyak
//! averaging with `tau`. Exploration: uniform random actions for the first `learning_starts`
//! env steps (SB3), then pi(s) + N(0, 0.1^2) clipped to [-1, 1] (the TD3 paper's noise; SB3
//! adds none by default). Adam with PyTorch's defaults, PyTorch's default layer init. Every
//! random draw comes from the learner's own streams.

mod config;
mod learner;

pub use config::{Td3Config, DEFAULT_CAPACITY};
pub use learner::Td3;

use crate::agent::hyperparameters::HyperError;
use crate::agent::off_policy::{
    parse_off_policy, resolve_off_policy, OffPolicyAgent, UpdateSchedule,
};
use crate::agent::Registered;
use crate::agent::{Agent, BuildContext, RunLength};

pub const REGISTERED: Registered = Registered {
    name: "td3",
    resolve,
    build,
};

fn resolve(value: &serde_yaml::Value, run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    resolve_off_policy::<Td3Config>(value, run, DEFAULT_CAPACITY)
}

fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let (cfg, sections) = parse_off_policy::<Td3Config>(value, ctx.run_length(), DEFAULT_CAPACITY)?;
    let schedule = UpdateSchedule {
        batch_size: cfg.batch_size,
        learning_starts: cfg.learning_starts,
        updates_per_episode: 0,
        train_freq: cfg.train_freq,
        gradient_steps: cfg.gradient_steps,
    };
    let learner = Td3::new(cfg, ctx.dims.obs, ctx.dims.goal, ctx.dims.action, ctx.seed)
        .map_err(|e| e.within("hyperparameters"))?;
    Ok(Box::new(OffPolicyAgent::new(
        "td3", learner, &sections, schedule, ctx,
    )?))
}
