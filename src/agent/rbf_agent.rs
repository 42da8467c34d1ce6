//! `rbf_dqn` as an [`Agent`](super::Agent): the learner of [`super::rbf_dqn`] on the shared
//! off-policy loop (buffer, HER, PER, normalisation), updated after every episode.

use super::off_policy::{
    join_sections, split_sections, LearnerUpdate, OffPolicyAgent, OffPolicyLearner, UpdateSchedule,
};
use super::rbf_dqn::{RbfDqn, RbfDqnConfig};
use super::{Agent, BuildContext, HyperError};
use crate::buffer::Batch;
use crate::experiment::checkpoint::{Checkpoint, CheckpointError};

impl OffPolicyLearner for RbfDqn {
    fn act(&mut self, input: &[f32], explore: bool, episode: u64, _env_steps: u64) -> Vec<f32> {
        RbfDqn::act(self, input, explore, episode)
    }

    fn update(&mut self, batch: &Batch) -> anyhow::Result<LearnerUpdate> {
        let out = RbfDqn::update(self, batch)?;
        Ok(LearnerUpdate {
            loss: out.loss,
            td_errors: out.td_errors,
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
}

fn parse(
    value: &serde_yaml::Value,
    episodes: u64,
) -> Result<(RbfDqnConfig, super::off_policy::Sections), HyperError> {
    let sections = split_sections(value, episodes)?;
    let cfg: RbfDqnConfig = serde_yaml::from_value(sections.learner.clone())
        .map_err(|e| HyperError::new("hyperparameters", e.to_string()))?;
    cfg.validate()
        .map_err(|e| HyperError::new(format!("hyperparameters.{}", e.key), e.reason))?;
    Ok((cfg, sections))
}

pub fn resolve(value: &serde_yaml::Value, episodes: u64) -> Result<serde_yaml::Value, HyperError> {
    let (cfg, sections) = parse(value, episodes)?;
    Ok(join_sections(
        serde_yaml::to_value(&cfg).expect("config serialises"),
        &sections,
    ))
}

pub fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let (cfg, sections) = parse(value, ctx.episodes)?;
    let schedule = UpdateSchedule {
        batch_size: cfg.batch_size,
        learning_starts: cfg.learning_starts,
        updates_per_episode: cfg.updates_per_episode,
        train_freq: 0,
        gradient_steps: 0,
    };
    let learner = RbfDqn::new(cfg, ctx.dims.obs, ctx.dims.goal, ctx.dims.action, ctx.seed)
        .map_err(|e| HyperError::new(format!("hyperparameters.{}", e.key), e.reason))?;
    Ok(Box::new(OffPolicyAgent::new(
        "rbf_dqn", learner, &sections, schedule, ctx,
    )?))
}
