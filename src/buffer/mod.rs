//! Transition storage, uniform and prioritized sampling, hindsight relabelling.
//!
//! A [`ReplayBuffer`] stores the steps of goal-conditioned episodes in a ring of f32 rows
//! ([`storage`] explains the layout), samples completed episodes uniformly or by priority
//! ([`tree`]), relabels goals at sample time ([`HerStrategy`]) and saves itself into a
//! checkpoint section. Batches are plain arrays; they become tensors at the learner.

pub mod batch;
pub mod config;
mod persist;
pub mod storage;
pub mod tree;

pub use batch::Batch;
pub use config::{
    BetaSchedule, BufferConfig, HerConfig, HerStrategy, PerConfig, RelabelMix, RelabelledDone,
};
pub use storage::{Dims, ReplayBuffer};
pub use tree::PriorityTree;

use crate::env::GoalObs;

/// One training transition as the run loop sees it.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    pub obs: &'a GoalObs,
    pub action: &'a [f32],
    pub reward: f32,
    pub next_obs: &'a GoalObs,
    /// The episode ended for a reason other than the time limit (success).
    pub terminated: bool,
    /// The episode hit the step limit.
    pub truncated: bool,
}

/// What can go wrong using a buffer; each message names the value at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BufferError {
    #[error("invalid buffer config: {0}")]
    Config(String),
    /// A value of the `buffer:` section out of range; `key` is relative to it (`per.alpha`).
    #[error("invalid buffer config: buffer.{key}: {message}")]
    Invalid { key: &'static str, message: String },
    #[error("cannot store transition: {0}")]
    Push(String),
    #[error("cannot sample: {0}")]
    Sample(String),
    #[error("cannot update priorities: {0}")]
    Priority(String),
}
