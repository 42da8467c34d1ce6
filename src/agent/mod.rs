//! Learners on one small trait; the run loop drives them.
//!
//! Rooms, each importing only from the ones listed before it:
//! - `simd`: explicit vector loops (the RBF kernel's pair loop, the fused optimizer steps, tanh,
//!   LayerNorm with its activation),
//!   the only `unsafe` outside `src/mujoco/`;
//! - [`nn`]: networks and their numerics (layers, MLPs, optimizers, normalizers, Gaussians,
//!   the RBF kernel);
//! - [`hyperparameters`], [`batch`], [`saved`]: what every learner shares (its config checks,
//!   replay batches as tensors, its checkpoint sections);
//! - [`off_policy`]: the replay loop that RBF-DQN, TD3, SAC and CQN run on, and what only the
//!   actor-critics share;
//! - one folder per learner ([`rbf_dqn`], [`td3`], [`sac`], [`ppo`], [`random`], [`cqn`]): its
//!   `mod.rs` (what it is, and its `REGISTERED` entry: resolve and build), `config.rs` (its
//!   hyperparameters) and `learner.rs` (its networks and updates);
//! - [`registry`]: every learner by name, and the two calls the run uses (resolve, build);
//!   the entry type it lists, [`Registered`], is here, so that learners need not import it.

pub mod batch;
pub mod hyperparameters;
pub mod nn;
pub mod off_policy;
pub mod registry;
pub mod saved;
pub mod simd;

pub mod cqn;
pub mod ppo;
pub mod random;
pub mod rbf_dqn;
pub mod sac;
pub mod td3;

pub use crate::buffer::Transition;
use crate::env::GoalObs;
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use hyperparameters::HyperError;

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

/// Wall seconds an agent spent sampling batches (with their normalisation) and in gradient
/// steps (with priority updates) since it was built; for benches, not saved.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LearningTime {
    pub sampling: f64,
    pub updates: f64,
}

/// A learner's diagnostics summed since they were last taken: (name, sum, count).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Diagnostics(Vec<(&'static str, f64, u64)>);

impl Diagnostics {
    pub fn add(&mut self, name: &'static str, value: f64) {
        match self.0.iter_mut().find(|d| d.0 == name) {
            Some(d) => {
                d.1 += value;
                d.2 += 1;
            }
            None => self.0.push((name, value, 1)),
        }
    }

    /// Each name's mean, in the order first added; empties the sums.
    pub fn take(&mut self) -> Vec<(&'static str, f64)> {
        std::mem::take(&mut self.0)
            .into_iter()
            .map(|(n, sum, count)| (n, sum / count as f64))
            .collect()
    }
}

/// A learner. It owns its networks, optimizers, buffer and random generators; everything it
/// owns goes into [`Agent::save`] so that a resumed run continues exactly.
pub trait Agent: Send {
    /// An action in [-1, 1]^A. `explore` is the training behaviour; without it the action is
    /// greedy and deterministic (evaluation).
    fn act(&mut self, obs: &GoalObs, explore: bool) -> Vec<f32>;
    /// Records a training transition; learners that update per step do it here.
    fn observe(&mut self, t: &Transition) -> anyhow::Result<UpdateStats>;
    /// Called after each training episode (`episode` counts from 1); learners that update per
    /// episode do it here. If a stop request (see [`Agent::watch_stop`]) cuts the work short,
    /// it returns early with [`Agent::end_episode_pending`] true; the rest is saved in the
    /// checkpoint and done by [`Agent::finish_end_episode`], which then returns the stats of
    /// all of it.
    fn end_episode(&mut self, episode: u64) -> anyhow::Result<UpdateStats>;
    /// The run's stop flag, for learners whose end-of-episode work is long.
    fn watch_stop(&mut self, _stop: std::sync::Arc<std::sync::atomic::AtomicBool>) {}
    fn end_episode_pending(&self) -> bool {
        false
    }
    fn finish_end_episode(&mut self) -> anyhow::Result<UpdateStats> {
        Ok(UpdateStats::default())
    }
    /// The learner's own diagnostics since the last call (name, mean over its updates), for
    /// TensorBoard. Reading them must not change what the learner computes.
    fn take_diagnostics(&mut self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// The exploration parameter in effect (epsilon or noise scale), for the CSV.
    fn exploration(&self) -> f64;
    fn save(&self, ck: &mut Checkpoint);
    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError>;
    /// The number format of the layer products (recorded with the run's versions), for
    /// learners that have a choice.
    fn layer_precision(&self) -> Option<&'static str> {
        None
    }
    /// Where learning's time went, for agents that measure it.
    fn learning_time(&self) -> Option<LearningTime> {
        None
    }
}

/// What hyperparameters are checked against: the run's length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunLength {
    pub episodes: u64,
    pub max_steps: usize,
}

/// Dimensions a learner is built for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    pub obs: usize,
    pub goal: usize,
    pub action: usize,
}

/// What a learner is built for: sizes, the goal space (for HER), the run seed (learners derive
/// their own streams from it) and the run's length (for schedules).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuildContext {
    pub dims: Dims,
    pub goal_space: crate::env::GoalSpace,
    pub seed: u64,
    pub episodes: u64,
    pub max_steps: usize,
}

impl BuildContext {
    pub fn run_length(&self) -> RunLength {
        RunLength {
            episodes: self.episodes,
            max_steps: self.max_steps,
        }
    }
}

/// Checks a learner's hyperparameters and returns them with every default written out.
pub type Resolve = fn(&serde_yaml::Value, RunLength) -> Result<serde_yaml::Value, HyperError>;

/// Builds a learner from its resolved hyperparameters.
pub type Build = fn(&serde_yaml::Value, &BuildContext) -> Result<Box<dyn Agent>, HyperError>;

/// A registered learner: its `algorithm:` name, how its hyperparameters are checked and
/// written out with every default, and how it is built from them.
pub struct Registered {
    pub name: &'static str,
    pub resolve: Resolve,
    pub build: Build,
}
