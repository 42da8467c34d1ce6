//! Off-policy learners (RBF-DQN, TD3, SAC, CQN) behind the [`Agent`] trait: a learner, its replay
//! buffer (uniform or PER, optionally HER) and optional input normalisers, updated after each
//! episode and/or every few env steps.
//!
//! Hyperparameters of such an algorithm are one mapping: the learner's own keys, plus
//! `buffer:` (a [`BufferConfig`]) and `normalize:` (a [`NormalizeConfig`]).

pub mod actor_critic;

use crate::agent::hyperparameters::{from_section, HyperError, Hyperparameters};
use crate::agent::nn::normalizer::{NormalizeConfig, Normalizer};
use crate::agent::{
    Agent, BuildContext, Diagnostics, LearningTime, RunLength, Transition, UpdateStats,
};
use crate::buffer::{Batch, BufferConfig, BufferError, ReplayBuffer};
use crate::env::GoalObs;
use crate::rng::stream;
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// When gradient steps happen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateSchedule {
    pub batch_size: usize,
    /// Updates start once the buffer holds this many transitions.
    pub learning_starts: usize,
    /// Gradient steps after each training episode (RBF-DQN).
    pub updates_per_episode: usize,
    /// Every `train_freq` env steps, `gradient_steps` updates (TD3, SAC); 0 disables.
    pub train_freq: usize,
    pub gradient_steps: usize,
}

/// One learner update on a batch: the loss and per-transition |TD errors| (for PER).
pub struct LearnerUpdate {
    pub loss: f64,
    pub td_errors: Vec<f32>,
    /// The learner's own diagnostics of this update (name, value), for TensorBoard.
    pub diagnostics: Vec<(&'static str, f64)>,
}

/// What an off-policy learner provides.
pub trait OffPolicyLearner: Send {
    /// `input` is the (normalised) observation ++ desired goal; `episode` counts from 1.
    fn act(&mut self, input: &[f32], explore: bool, episode: u64, env_steps: u64) -> Vec<f32>;
    fn update(&mut self, batch: &Batch) -> Result<LearnerUpdate>;
    /// An update on an n-step batch whose row i bootstraps with `discount[i]` (gamma^m, see
    /// [`ReplayBuffer::sample_n_step_into`]); learners without n-step returns refuse it.
    fn update_discounted(&mut self, batch: &Batch, discount: &[f32]) -> Result<LearnerUpdate> {
        let _ = (batch, discount);
        anyhow::bail!("this learner takes one-step batches only")
    }
    fn exploration(&self, episode: u64, env_steps: u64) -> f64;
    fn save(&self, ck: &mut Checkpoint, prefix: &str);
    fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError>;
    /// The number format of the layer products, for learners that have a choice.
    fn layer_precision(&self) -> Option<&'static str> {
        None
    }
}

/// The split of an off-policy algorithm's hyperparameter mapping.
pub struct Sections {
    pub learner: serde_yaml::Value,
    pub buffer: BufferConfig,
    pub normalize: NormalizeConfig,
}

const SECTION_KEYS: [&str; 2] = ["buffer", "normalize"];

/// Splits and checks the `buffer` and `normalize` sections; the rest belongs to the learner.
pub fn split_sections(value: &serde_yaml::Value, run: RunLength) -> Result<Sections, HyperError> {
    let mut map = match value {
        serde_yaml::Value::Null => serde_yaml::Mapping::new(),
        serde_yaml::Value::Mapping(m) => m.clone(),
        _ => return Err(HyperError::new("hyperparameters", "must be a mapping")),
    };
    let mut take = |key: &str| map.remove(serde_yaml::Value::from(key));
    let mut buffer_value = take("buffer").unwrap_or(serde_yaml::Value::Mapping(Default::default()));
    // PER's beta reaches 1 at the end of the run unless told otherwise.
    if let Some(per) = buffer_value.get_mut("per").and_then(|p| p.as_mapping_mut()) {
        per.entry("beta_horizon".into())
            .or_insert_with(|| serde_yaml::Value::from(run.episodes));
    }
    let buffer: BufferConfig = from_section(buffer_value, "hyperparameters.buffer")?;
    buffer.validate().map_err(|e| match e {
        BufferError::Invalid { key, message } => {
            HyperError::new(format!("hyperparameters.buffer.{key}"), message)
        }
        other => HyperError::new("hyperparameters.buffer", other.to_string()),
    })?;
    let rows = run.max_steps + 1;
    if buffer.capacity < rows {
        return Err(HyperError::new(
            "hyperparameters.buffer.capacity",
            format!(
                "{} rows cannot hold one episode of max_steps = {} (it needs {rows})",
                buffer.capacity, run.max_steps
            ),
        ));
    }
    let normalize: NormalizeConfig = match take("normalize") {
        Some(v) => from_section(v, "hyperparameters.normalize")?,
        None => NormalizeConfig::default(),
    };
    if !(normalize.clip.is_finite() && normalize.clip > 0.0) {
        return Err(HyperError::new(
            "hyperparameters.normalize.clip",
            "must be a number > 0",
        ));
    }
    Ok(Sections {
        learner: serde_yaml::Value::Mapping(map),
        buffer,
        normalize,
    })
}

/// Joins a resolved learner mapping with the sections again (for run.yaml).
pub fn join_sections(learner: serde_yaml::Value, s: &Sections) -> serde_yaml::Value {
    let mut map = match learner {
        serde_yaml::Value::Mapping(m) => m,
        _ => serde_yaml::Mapping::new(),
    };
    for key in SECTION_KEYS {
        let v = match key {
            "buffer" => serde_yaml::to_value(&s.buffer),
            _ => serde_yaml::to_value(&s.normalize),
        }
        .expect("sections serialise");
        map.insert(key.into(), v);
    }
    serde_yaml::Value::Mapping(map)
}

pub struct OffPolicyAgent<L: OffPolicyLearner> {
    name: &'static str,
    learner: L,
    buffer: ReplayBuffer,
    obs_norm: Option<Normalizer>,
    goal_norm: Option<Normalizer>,
    schedule: UpdateSchedule,
    per: bool,
    /// Completed training episodes.
    episodes: u64,
    env_steps: u64,
    /// End-of-episode gradient steps not yet done (a stop request came first).
    pending_updates: usize,
    /// What the end-of-episode updates did so far.
    pending_stats: UpdateStats,
    stop: Option<Arc<AtomicBool>>,
    input: Vec<f32>,
    batch: Batch,
    /// n-step returns (n, gamma) when the learner asked for them.
    n_step: Option<(usize, f64)>,
    discount: Vec<f32>,
    /// Not checkpointed: an episode resumed mid-update reports its later updates only.
    diagnostics: Diagnostics,
    /// Not checkpointed; read by benches only.
    time: LearningTime,
}

#[derive(Serialize, Deserialize)]
struct Counters {
    episodes: u64,
    env_steps: u64,
    #[serde(default)]
    pending_updates: usize,
    #[serde(default)]
    pending_stats: (u64, f64, u64),
}

impl<L: OffPolicyLearner> OffPolicyAgent<L> {
    pub fn new(
        name: &'static str,
        learner: L,
        sections: &Sections,
        schedule: UpdateSchedule,
        ctx: &BuildContext,
    ) -> Result<Self, HyperError> {
        let dims = crate::buffer::Dims {
            obs: ctx.dims.obs,
            goal: ctx.dims.goal,
            action: ctx.dims.action,
        };
        let buffer = ReplayBuffer::new(
            sections.buffer.clone(),
            dims,
            ctx.goal_space,
            stream(ctx.seed, "buffer", 0),
        )
        .map_err(|e| HyperError::new("hyperparameters.buffer", e.to_string()))?;
        let (obs_norm, goal_norm) = if sections.normalize.enabled {
            (
                Some(Normalizer::new(ctx.dims.obs, sections.normalize.clip)),
                Some(Normalizer::new(ctx.dims.goal, sections.normalize.clip)),
            )
        } else {
            (None, None)
        };
        Ok(OffPolicyAgent {
            name,
            learner,
            per: sections.buffer.per.is_some(),
            buffer,
            obs_norm,
            goal_norm,
            schedule,
            episodes: 0,
            env_steps: 0,
            pending_updates: 0,
            pending_stats: UpdateStats::default(),
            stop: None,
            input: Vec::new(),
            batch: Batch::default(),
            n_step: None,
            discount: Vec::new(),
            diagnostics: Diagnostics::default(),
            time: LearningTime::default(),
        })
    }

    /// Samples `n`-step returns discounted by `gamma` (n > 1; 1 keeps one-step batches).
    pub fn with_n_step(mut self, n: usize, gamma: f64) -> Self {
        self.n_step = (n > 1).then_some((n, gamma));
        self
    }

    pub fn learner(&self) -> &L {
        &self.learner
    }

    fn ready(&self) -> bool {
        self.buffer.len() >= self.schedule.learning_starts.max(1)
    }

    /// One gradient step on a sampled batch; returns the loss.
    fn gradient_step(&mut self) -> Result<f64> {
        let start = Instant::now();
        match self.n_step {
            Some((n, gamma)) => self.buffer.sample_n_step_into(
                self.schedule.batch_size,
                None,
                n,
                gamma,
                &mut self.batch,
                &mut self.discount,
            ),
            None => self
                .buffer
                .sample_into(self.schedule.batch_size, None, &mut self.batch),
        }
        .context("sampling a batch")?;
        if let (Some(on), Some(gn)) = (&self.obs_norm, &self.goal_norm) {
            on.apply(&mut self.batch.obs);
            on.apply(&mut self.batch.next_obs);
            gn.apply(&mut self.batch.desired_goal);
        }
        let sampled = Instant::now();
        let out = match self.n_step {
            Some(_) => self
                .learner
                .update_discounted(&self.batch, &self.discount)?,
            None => self.learner.update(&self.batch)?,
        };
        if self.per {
            self.buffer
                .update_priorities(&self.batch.indices, &out.td_errors)
                .context("updating priorities")?;
        }
        for &(name, value) in &out.diagnostics {
            self.diagnostics.add(name, value);
        }
        self.time.sampling += (sampled - start).as_secs_f64();
        self.time.updates += sampled.elapsed().as_secs_f64();
        Ok(out.loss)
    }

    fn record(stats: &mut UpdateStats, loss: f64) {
        stats.gradient_steps += 1;
        stats.loss_sum += loss;
        stats.loss_count += 1;
    }

    fn stop_requested(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst))
    }
}

impl<L: OffPolicyLearner> Agent for OffPolicyAgent<L> {
    fn act(&mut self, obs: &GoalObs, explore: bool) -> Vec<f32> {
        // VecNormalize's order: a new training observation joins the statistics before it is
        // normalised (observation and desired goal, each with its own statistics).
        if explore {
            if let (Some(on), Some(gn)) = (&mut self.obs_norm, &mut self.goal_norm) {
                on.update(&obs.observation);
                gn.update(&obs.desired_goal);
            }
        }
        self.input.clear();
        self.input.extend_from_slice(&obs.observation);
        let split = self.input.len();
        self.input.extend_from_slice(&obs.desired_goal);
        if let (Some(on), Some(gn)) = (&self.obs_norm, &self.goal_norm) {
            let (o, g) = self.input.split_at_mut(split);
            on.apply(o);
            gn.apply(g);
        }
        let input = std::mem::take(&mut self.input);
        let a = self
            .learner
            .act(&input, explore, self.episodes + 1, self.env_steps);
        self.input = input;
        a
    }

    fn observe(&mut self, t: &Transition) -> Result<UpdateStats> {
        self.buffer
            .push(t)
            .with_context(|| format!("{}: storing a transition", self.name))?;
        self.env_steps += 1;
        let mut stats = UpdateStats::default();
        let f = self.schedule.train_freq;
        if f > 0 && self.env_steps.is_multiple_of(f as u64) && self.ready() {
            for _ in 0..self.schedule.gradient_steps {
                let loss = self.gradient_step()?;
                Self::record(&mut stats, loss);
            }
        }
        Ok(stats)
    }

    fn end_episode(&mut self, episode: u64) -> Result<UpdateStats> {
        self.buffer.end_episode();
        self.episodes = episode;
        self.buffer.set_progress(episode);
        self.pending_updates = if self.ready() {
            self.schedule.updates_per_episode
        } else {
            0
        };
        self.pending_stats = UpdateStats::default();
        self.finish_end_episode()
    }

    fn watch_stop(&mut self, stop: Arc<AtomicBool>) {
        self.stop = Some(stop);
    }

    fn end_episode_pending(&self) -> bool {
        self.pending_updates > 0
    }

    fn finish_end_episode(&mut self) -> Result<UpdateStats> {
        while self.pending_updates > 0 {
            if self.stop_requested() {
                return Ok(UpdateStats::default());
            }
            let loss = self.gradient_step()?;
            Self::record(&mut self.pending_stats, loss);
            self.pending_updates -= 1;
        }
        Ok(std::mem::take(&mut self.pending_stats))
    }

    fn exploration(&self) -> f64 {
        self.learner.exploration(self.episodes + 1, self.env_steps)
    }

    fn take_diagnostics(&mut self) -> Vec<(&'static str, f64)> {
        self.diagnostics.take()
    }

    fn layer_precision(&self) -> Option<&'static str> {
        self.learner.layer_precision()
    }

    fn learning_time(&self) -> Option<LearningTime> {
        Some(self.time)
    }

    fn save(&self, ck: &mut Checkpoint) {
        self.learner.save(ck, "agent.learner");
        self.buffer.save(ck, "agent.buffer");
        if let (Some(on), Some(gn)) = (&self.obs_norm, &self.goal_norm) {
            on.save(ck, "agent.obs_norm");
            gn.save(ck, "agent.goal_norm");
        }
        ck.put_json(
            "agent.counters",
            &Counters {
                episodes: self.episodes,
                env_steps: self.env_steps,
                pending_updates: self.pending_updates,
                pending_stats: (
                    self.pending_stats.gradient_steps,
                    self.pending_stats.loss_sum,
                    self.pending_stats.loss_count,
                ),
            },
        );
    }

    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        self.learner.load(ck, "agent.learner")?;
        self.buffer.load(ck, "agent.buffer")?;
        if let (Some(on), Some(gn)) = (&mut self.obs_norm, &mut self.goal_norm) {
            on.load(ck, "agent.obs_norm")?;
            gn.load(ck, "agent.goal_norm")?;
        }
        let c: Counters = ck.get_json("agent.counters")?;
        self.episodes = c.episodes;
        self.env_steps = c.env_steps;
        self.pending_updates = c.pending_updates;
        let (gradient_steps, loss_sum, loss_count) = c.pending_stats;
        self.pending_stats = UpdateStats {
            gradient_steps,
            loss_sum,
            loss_count,
        };
        Ok(())
    }
}

/// Splits an off-policy hyperparameter mapping (learner keys, `buffer:`, `normalize:`), with
/// the buffer's capacity defaulting to `capacity` rows, and checks the learner's keys.
pub fn parse_off_policy<C: Hyperparameters>(
    value: &serde_yaml::Value,
    run: RunLength,
    capacity: usize,
) -> Result<(C, Sections), HyperError> {
    let mut value = match value {
        serde_yaml::Value::Null => serde_yaml::Value::Mapping(Default::default()),
        v => v.clone(),
    };
    if let Some(map) = value.as_mapping_mut() {
        let buffer = map
            .entry("buffer".into())
            .or_insert_with(|| serde_yaml::Value::Mapping(Default::default()));
        if let Some(b) = buffer.as_mapping_mut() {
            b.entry("capacity".into())
                .or_insert_with(|| serde_yaml::Value::from(capacity as u64));
        }
    }
    let sections = split_sections(&value, run)?;
    let cfg: C = from_section(sections.learner.clone(), "hyperparameters")?;
    cfg.validate().map_err(|e| e.within("hyperparameters"))?;
    Ok((cfg, sections))
}

/// The resolved mapping (every default written out) of an off-policy learner.
pub fn resolve_off_policy<C: Hyperparameters>(
    value: &serde_yaml::Value,
    run: RunLength,
    capacity: usize,
) -> Result<serde_yaml::Value, HyperError> {
    let (cfg, sections) = parse_off_policy::<C>(value, run, capacity)?;
    Ok(join_sections(
        serde_yaml::to_value(&cfg).expect("config serialises"),
        &sections,
    ))
}
