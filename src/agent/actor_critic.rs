//! Pieces the actor-critic baselines (TD3, SAC, PPO) share: range checks that name their key,
//! batches as tensors, Q-networks on (input, action), and saving and restoring named networks.

use super::nets::Mlp;
use super::off_policy::{join_sections, split_sections, Sections};
use super::optim::Adam;
use super::{HyperError, RunLength};
use crate::buffer::Batch;
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use tch::{Kind, Tensor};

/// A hyperparameter out of range: its key (relative to `hyperparameters`) and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct InvalidConfig {
    pub key: &'static str,
    pub reason: String,
}

impl InvalidConfig {
    pub fn into_hyper(self) -> HyperError {
        HyperError::new(format!("hyperparameters.{}", self.key), self.reason)
    }
}

pub fn bad(key: &'static str, reason: String) -> InvalidConfig {
    InvalidConfig { key, reason }
}

pub fn check_positive(key: &'static str, v: f64) -> Result<(), InvalidConfig> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be a finite number > 0, got {v}")))
    }
}

pub fn check_non_negative(key: &'static str, v: f64) -> Result<(), InvalidConfig> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be a finite number >= 0, got {v}")))
    }
}

/// v in (0, 1].
pub fn check_fraction(key: &'static str, v: f64) -> Result<(), InvalidConfig> {
    if v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be in (0, 1], got {v}")))
    }
}

/// v in [0, 1].
pub fn check_unit(key: &'static str, v: f64) -> Result<(), InvalidConfig> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(bad(key, format!("must be in [0, 1], got {v}")))
    }
}

pub fn check_at_least(key: &'static str, v: usize, min: usize) -> Result<(), InvalidConfig> {
    if v >= min {
        Ok(())
    } else {
        Err(bad(key, format!("must be at least {min}, got {v}")))
    }
}

pub fn check_widths(key: &'static str, widths: &[usize]) -> Result<(), InvalidConfig> {
    if widths.is_empty() {
        return Err(bad(key, "needs at least one hidden layer".into()));
    }
    match widths.iter().position(|&h| h == 0) {
        Some(i) => Err(bad(
            key,
            format!("layer {i} has width 0; widths must be >= 1"),
        )),
        None => Ok(()),
    }
}

/// An off-policy learner config: serde defaults plus range checks.
pub trait LearnerConfig: serde::Serialize + serde::de::DeserializeOwned {
    fn validate(&self) -> Result<(), InvalidConfig>;
}

/// Splits an off-policy hyperparameter mapping (learner keys, `buffer:`, `normalize:`), with
/// the buffer's capacity defaulting to `capacity` rows, and checks the learner's keys.
pub fn parse_off_policy<C: LearnerConfig>(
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
    let cfg: C = super::from_section(sections.learner.clone(), "hyperparameters")?;
    cfg.validate().map_err(InvalidConfig::into_hyper)?;
    Ok((cfg, sections))
}

/// The resolved mapping (every default written out) of an off-policy learner.
pub fn resolve_off_policy<C: LearnerConfig>(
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

/// A batch that does not fit the learner.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{learner} update: {reason}")]
pub struct BatchError {
    pub learner: &'static str,
    pub reason: String,
}

/// A replay batch as tensors: inputs (observation ++ goal) of s and s', actions, rewards,
/// done flags and, when they matter, importance-sampling weights.
pub struct BatchTensors {
    pub size: usize,
    pub x: Tensor,
    pub x_next: Tensor,
    pub action: Tensor,
    pub reward: Tensor,
    pub done: Tensor,
    /// `None` when every weight is 1 or weights are not applied.
    pub weights: Option<Tensor>,
}

/// Rows of observation ++ goal.
pub fn input_rows(obs: &[f32], goal: &[f32], n: usize, obs_dim: usize, goal_dim: usize) -> Tensor {
    let mut x = Vec::with_capacity(n * (obs_dim + goal_dim));
    for i in 0..n {
        x.extend_from_slice(&obs[i * obs_dim..(i + 1) * obs_dim]);
        x.extend_from_slice(&goal[i * goal_dim..(i + 1) * goal_dim]);
    }
    Tensor::of_slice(&x).reshape(&[n as i64, (obs_dim + goal_dim) as i64])
}

impl BatchTensors {
    /// Checks the batch against the learner's dimensions and converts it.
    pub fn new(
        learner: &'static str,
        b: &Batch,
        dims: (usize, usize, usize),
    ) -> Result<BatchTensors, BatchError> {
        b.check_shape(dims)
            .map_err(|reason| BatchError { learner, reason })?;
        let n = b.size;
        let (o, g, a) = dims;
        let weighted = b.weights.iter().any(|&w| w != 1.0);
        Ok(BatchTensors {
            size: n,
            x: input_rows(&b.obs, &b.desired_goal, n, o, g),
            x_next: input_rows(&b.next_obs, &b.desired_goal, n, o, g),
            action: Tensor::of_slice(&b.action).reshape(&[n as i64, a as i64]),
            reward: Tensor::of_slice(&b.reward),
            done: Tensor::of_slice(&b.done),
            weights: weighted.then(|| Tensor::of_slice(&b.weights)),
        })
    }

    /// mean((pred - target)^2), weighted when the batch carries weights.
    pub fn mse(&self, pred: &Tensor, target: &Tensor) -> Tensor {
        let sq = (pred - target).square();
        match &self.weights {
            Some(w) => (sq * w).mean(Kind::Float),
            None => sq.mean(Kind::Float),
        }
    }
}

/// Q(x, a) of a critic whose input is x ++ a; B values.
pub fn q_value(critic: &Mlp, x: &Tensor, a: &Tensor) -> Tensor {
    critic.forward(&Tensor::cat(&[x, a], 1)).reshape(&[-1])
}

/// Elementwise minimum of the critics' Q(x, a).
pub fn min_q(critics: &[Mlp], x: &Tensor, a: &Tensor) -> Tensor {
    let xa = Tensor::cat(&[x, a], 1);
    let mut q = critics[0].forward(&xa).reshape(&[-1]);
    for c in &critics[1..] {
        q = q.minimum(&c.forward(&xa).reshape(&[-1]));
    }
    q
}

/// One input row as a 1 x D tensor.
pub fn row(input: &[f32]) -> Tensor {
    Tensor::of_slice(input).reshape(&[1, input.len() as i64])
}

/// Checks saved tensors against ours (same names, same shapes, same count).
pub fn check_saved(
    section: &str,
    ours: &[(String, Tensor)],
    saved: &[(String, Tensor)],
) -> Result<(), CheckpointError> {
    let err = |reason: String| CheckpointError::Section {
        section: section.to_string(),
        reason,
    };
    if saved.len() != ours.len() {
        return Err(err(format!(
            "{} tensors, expected {}",
            saved.len(),
            ours.len()
        )));
    }
    for ((name, t), (sname, s)) in ours.iter().zip(saved) {
        if name != sname || t.size() != s.size() {
            return Err(err(format!(
                "found {sname} {:?} where {name} {:?} was expected",
                s.size(),
                t.size()
            )));
        }
    }
    Ok(())
}

/// Copies checked saved tensors into ours.
pub fn copy_saved(ours: &mut [(String, Tensor)], saved: &[(String, Tensor)]) {
    tch::no_grad(|| {
        for ((_, t), (_, s)) in ours.iter_mut().zip(saved) {
            t.copy_(s);
        }
    });
}

/// The error of a checkpoint written for another architecture.
pub fn arch_mismatch(section: &str, theirs: String, ours: String) -> CheckpointError {
    CheckpointError::Section {
        section: section.to_string(),
        reason: format!("written for {theirs}, this learner is {ours}"),
    }
}

/// Uniform actions in [-1, 1]^A.
pub fn uniform_action(rng: &mut crate::rng::Rng, action_dim: usize) -> Vec<f32> {
    use rand::Rng as _;
    (0..action_dim)
        .map(|_| rng.gen_range(-1.0f32..=1.0))
        .collect()
}

/// Loads several optimizers from `ck`; if any fails, every one is put back as it was.
pub fn load_optimizers(
    ck: &Checkpoint,
    optimizers: &mut [(&mut Adam, String)],
) -> Result<(), CheckpointError> {
    let mut backup = Checkpoint::new();
    for (i, (opt, _)) in optimizers.iter().enumerate() {
        opt.save(&mut backup, &format!("{i}"));
    }
    let mut result = Ok(());
    for (opt, name) in optimizers.iter_mut() {
        result = opt.load(ck, name);
        if result.is_err() {
            break;
        }
    }
    if result.is_err() {
        for (i, (opt, _)) in optimizers.iter_mut().enumerate() {
            opt.load(&backup, &format!("{i}"))
                .expect("an optimizer reloads its own state");
        }
    }
    result
}
