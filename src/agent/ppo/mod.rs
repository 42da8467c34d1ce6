//! PPO (Schulman et al., "Proximal Policy Optimization Algorithms", 2017) with
//! stable-baselines3's defaults, as an [`Agent`] of its own (no replay buffer).
//!
//! Policy: a = mean(s) + exp(log_std) z with a state-independent log_std (initialised at 0),
//! separate policy and value MLPs (Tanh, orthogonal init: gain sqrt 2 hidden, 0.01 policy
//! output, 1 value output, zero biases) on s = observation ++ desired goal, optionally
//! normalised by running mean/std. The env receives the sample clipped to [-1, 1]; the rollout
//! keeps the unclipped sample for the log-density (as SB3).
//!
//! Rollouts hold `n_steps` training transitions and cross episode boundaries. Each step stores
//! V(s_t) and V(s_{t+1}), the latter 0 when the episode terminated (success) and the value of
//! the next observation otherwise (the time-limit truncation and the rollout's last step are
//! bootstrapped). GAE: delta_t = r_t + gamma V(s_{t+1}) - V(s_t),
//! A_t = delta_t + gamma lambda (1 - end_t) A_{t+1}, where end_t marks any episode end; the
//! value target is A_t + V(s_t). The update, run inside `observe` when the rollout is full:
//! `n_epochs` passes over shuffled minibatches of `batch_size`, advantages normalised per
//! minibatch, clipped surrogate + vf_coef MSE - ent_coef entropy, gradients clipped to a
//! joint norm of `max_grad_norm`, Adam (eps 1e-5). Every random draw comes from the agent's
//! own streams; the rollout, the pending step, the normaliser, the optimizer and the counters
//! are all in the checkpoint, so a run stopped in the middle of a rollout resumes exactly.

mod config;
mod learner;
mod rollout;

pub use config::PpoConfig;
pub use learner::Ppo;
pub use rollout::{gae, Rollout};

use crate::agent::hyperparameters::{parse_as, HyperError};
use crate::agent::Registered;
use crate::agent::{Agent, BuildContext, RunLength};

pub const REGISTERED: Registered = Registered {
    name: "ppo",
    resolve,
    build,
};

/// Checks PPO's hyperparameters and writes every default out.
fn resolve(value: &serde_yaml::Value, _run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    Ok(serde_yaml::to_value(parse_as::<PpoConfig>(value)?).expect("config serialises"))
}

fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let cfg: PpoConfig = parse_as(value)?;
    Ok(Box::new(
        Ppo::new(cfg, ctx.dims, ctx.seed).map_err(|e| e.within("hyperparameters"))?,
    ))
}
