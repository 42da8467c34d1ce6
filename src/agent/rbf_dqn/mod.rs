//! `rbf_dqn` as an [`Agent`](super::Agent): the learner of [`super::rbf_dqn`] on the shared
//! off-policy loop (buffer, HER, PER, normalisation), updated after every episode.

use super::off_policy::{
    parse_off_policy, resolve_off_policy, LearnerUpdate, OffPolicyAgent, OffPolicyLearner,
    UpdateSchedule,
};
use super::rbf_dqn::{RbfDqn, RbfDqnConfig};
use super::{Agent, BuildContext, HyperError, RunLength};
use crate::buffer::Batch;
use crate::store::checkpoint::{Checkpoint, CheckpointError};

impl OffPolicyLearner for RbfDqn {
    fn act(&mut self, input: &[f32], explore: bool, episode: u64, _env_steps: u64) -> Vec<f32> {
        RbfDqn::act(self, input, explore, episode)
    }

    fn update(&mut self, batch: &Batch) -> anyhow::Result<LearnerUpdate> {
        let out = RbfDqn::update(self, batch)?;
        Ok(LearnerUpdate {
            loss: out.loss,
            td_errors: out.td_errors,
            diagnostics: vec![("mean_q", out.mean_q)],
        })
    }

    fn exploration(&self, episode: u64, _env_steps: u64) -> f64 {
        self.exploration_value(episode)
    }

    fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        RbfDqn::save(self, ck, prefix)
    }

    fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        RbfDqn::load(self, ck, prefix)
    }

    fn layer_precision(&self) -> Option<&'static str> {
        Some(self.config().precision.name())
    }
}

/// The buffer holds 500k rows unless told otherwise (the seed paper's co-authors' setting).
const DEFAULT_CAPACITY: usize = 500_000;

pub fn resolve(value: &serde_yaml::Value, run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    resolve_off_policy::<RbfDqnConfig>(value, run, DEFAULT_CAPACITY)
}

pub fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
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
