//! Learners on one small trait; the run loop drives them.

pub mod nets;
pub mod optim;
pub mod rbf_dqn;
pub mod rbf_kernel;

use crate::env::GoalObs;
use crate::experiment::checkpoint::{Checkpoint, CheckpointError};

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

/// What learning did during a call, for the per-episode CSV row.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub gradient_steps: u64,
    pub loss_sum: f64,
    pub loss_count: u64,
}

impl UpdateStats {
    pub fn add(&mut self, other: UpdateStats) {
        self.gradient_steps += other.gradient_steps;
        self.loss_sum += other.loss_sum;
        self.loss_count += other.loss_count;
    }

    /// Mean loss, NaN when nothing was learned.
    pub fn mean_loss(&self) -> f64 {
        if self.loss_count == 0 {
            f64::NAN
        } else {
            self.loss_sum / self.loss_count as f64
        }
    }
}

/// A learner. It owns its networks, optimizers, buffer and random generators; everything it
/// owns goes into [`Agent::save`] so that a resumed run continues exactly.
pub trait Agent: Send {
    /// An action in [-1, 1]^A. `explore` is the training behaviour; without it the action is
    /// greedy and deterministic (evaluation).
    fn act(&mut self, obs: &GoalObs, explore: bool) -> Vec<f32>;
    /// Records a training transition; learners that update per step do it here.
    fn observe(&mut self, t: &Transition) -> UpdateStats;
    /// Called after each training episode (`episode` counts from 1); learners that update per
    /// episode do it here.
    fn end_episode(&mut self, episode: u64) -> UpdateStats;
    /// The exploration parameter in effect (epsilon or noise scale), for the CSV.
    fn exploration(&self) -> f64;
    fn save(&self, ck: &mut Checkpoint);
    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError>;
}
