//! Transition storage, uniform and prioritized sampling, hindsight relabelling.
//!
//! A [`ReplayBuffer`] stores the steps of goal-conditioned episodes in a ring of f32 rows
//! ([`replay`] explains the layout), samples completed episodes uniformly or by priority
//! ([`tree`]), relabels goals at sample time ([`HerStrategy`]) and saves itself into a
//! checkpoint section. Batches are plain arrays; they become tensors at the learner.

pub mod batch;
pub mod config;
mod persist;
pub mod replay;
pub mod tree;

pub use batch::Batch;
pub use config::{BetaSchedule, BufferConfig, HerConfig, HerStrategy, PerConfig, RelabelMix};
pub use replay::{Dims, ReplayBuffer};
pub use tree::PriorityTree;

/// What can go wrong using a buffer; each message names the value at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BufferError {
    #[error("invalid buffer config: {0}")]
    Config(String),
    #[error("cannot store transition: {0}")]
    Push(String),
    #[error("cannot sample: {0}")]
    Sample(String),
    #[error("cannot update priorities: {0}")]
    Priority(String),
}
