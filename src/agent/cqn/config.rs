//! CQN's and DecQN's hyperparameters: the two presets, range checks and filling a run's
//! mapping from its preset.

use crate::agent::hyperparameters::{
    bad, check_at_least, check_fraction, check_non_negative, check_positive, check_unit,
    check_widths, HyperError, Hyperparameters,
};
use serde::{Deserialize, Serialize};

/// Replay capacity unless `buffer.capacity` says otherwise (CQN's RLBench config: 1e6).
pub const DEFAULT_CAPACITY: usize = 1_000_000;

/// Which paper's defaults fill the keys a run does not set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    Cqn,
    Decqn,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregation {
    /// Every level and dimension bootstraps on its own (CQN).
    Cqn,
    /// Q is the mean over dimensions (DecQN).
    Mean,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    Mse,
    Huber,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exploration {
    Gaussian,
    Epsilon,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BinValues {
    /// Bins are intervals; the action is the centre of the last level's interval (CQN).
    Intervals,
    /// One level; bin b is the value -1 + 2 b / (bins - 1) (DecQN's bang-bang for 2 bins).
    Grid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    Silu,
    Relu,
}

/// CQN / DecQN hyperparameters; `preset` picks whose defaults the other keys take (the README
/// lists them with their sources).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CqnConfig {
    pub preset: Preset,
    pub levels: usize,
    pub bins: usize,
    pub bin_values: BinValues,
    pub aggregation: Aggregation,
    pub hidden: Vec<usize>,
    pub layer_norm: bool,
    pub activation: Activation,
    pub dueling: bool,
    pub lr: f64,
    /// AdamW's decoupled weight decay (0: Adam).
    pub weight_decay: f64,
    pub adam_eps: f64,
    pub gamma: f64,
    pub n_step: usize,
    pub double_q: bool,
    pub loss: Loss,
    pub huber_delta: f64,
    /// Polyak coefficient of the target update (1: copy).
    pub tau: f64,
    /// The target moves every this many gradient steps.
    pub target_update_every: usize,
    pub batch_size: usize,
    /// Uniform random actions for this many env steps; updates start once the buffer holds
    /// this many transitions.
    pub learning_starts: usize,
    /// Every `train_freq` env steps, `gradient_steps` updates.
    pub train_freq: usize,
    pub gradient_steps: usize,
    pub exploration: Exploration,
    /// Std of the Gaussian exploration noise.
    pub exploration_std: f64,
    /// Per-dimension probability of a random action value.
    pub epsilon: f64,
}

impl CqnConfig {
    /// The defaults of `preset`.
    pub fn preset(preset: Preset) -> CqnConfig {
        let cqn = CqnConfig {
            preset: Preset::Cqn,
            levels: 3,
            bins: 5,
            bin_values: BinValues::Intervals,
            aggregation: Aggregation::Cqn,
            hidden: vec![512, 512],
            layer_norm: true,
            activation: Activation::Silu,
            dueling: false,
            lr: 5e-5,
            weight_decay: 0.1,
            adam_eps: 1e-8,
            gamma: 0.99,
            n_step: 1,
            double_q: true,
            loss: Loss::Mse,
            huber_delta: 1.0,
            tau: 0.02,
            target_update_every: 1,
            batch_size: 256,
            learning_starts: 2000,
            train_freq: 1,
            gradient_steps: 1,
            exploration: Exploration::Gaussian,
            exploration_std: 0.01,
            epsilon: 0.1,
        };
        match preset {
            Preset::Cqn => cqn,
            Preset::Decqn => CqnConfig {
                preset: Preset::Decqn,
                levels: 1,
                bins: 2,
                bin_values: BinValues::Grid,
                aggregation: Aggregation::Mean,
                lr: 1e-4,
                weight_decay: 0.0,
                n_step: 3,
                loss: Loss::Huber,
                tau: 1.0,
                target_update_every: 100,
                exploration: Exploration::Epsilon,
                ..cqn
            },
        }
    }
}

impl Default for CqnConfig {
    fn default() -> Self {
        CqnConfig::preset(Preset::Cqn)
    }
}

impl Hyperparameters for CqnConfig {
    fn validate(&self) -> Result<(), HyperError> {
        check_at_least("levels", self.levels, 1)?;
        check_at_least("bins", self.bins, 2)?;
        if self.bin_values == BinValues::Grid && self.levels != 1 {
            return Err(bad(
                "bin_values",
                format!("grid needs levels: 1, got levels: {}", self.levels),
            ));
        }
        if self
            .bins
            .checked_pow(self.levels as u32)
            .is_none_or(|c| c > 1 << 24)
        {
            return Err(bad(
                "levels",
                format!(
                    "bins^levels = {}^{} cells per dimension is beyond f32 resolution",
                    self.bins, self.levels
                ),
            ));
        }
        check_widths("hidden", &self.hidden)?;
        check_positive("lr", self.lr)?;
        check_non_negative("weight_decay", self.weight_decay)?;
        if self.lr * self.weight_decay >= 1.0 {
            return Err(bad(
                "weight_decay",
                format!(
                    "lr * weight_decay must be below 1, got {}",
                    self.lr * self.weight_decay
                ),
            ));
        }
        check_positive("adam_eps", self.adam_eps)?;
        check_fraction("gamma", self.gamma)?;
        check_at_least("n_step", self.n_step, 1)?;
        check_positive("huber_delta", self.huber_delta)?;
        check_fraction("tau", self.tau)?;
        check_at_least("target_update_every", self.target_update_every, 1)?;
        check_at_least("batch_size", self.batch_size, 1)?;
        check_at_least("train_freq", self.train_freq, 1)?;
        check_non_negative("exploration_std", self.exploration_std)?;
        check_unit("epsilon", self.epsilon)?;
        Ok(())
    }
}

/// The mapping with every key the run leaves out taken from its `preset` (default `cqn`).
pub(super) fn with_preset(value: &serde_yaml::Value) -> Result<serde_yaml::Value, HyperError> {
    let mut map = match value {
        serde_yaml::Value::Null => serde_yaml::Mapping::new(),
        serde_yaml::Value::Mapping(m) => m.clone(),
        _ => return Err(HyperError::new("hyperparameters", "must be a mapping")),
    };
    let preset = match map.get("preset") {
        None => Preset::Cqn,
        Some(v) => serde_yaml::from_value(v.clone()).map_err(|_| {
            HyperError::new(
                "hyperparameters.preset",
                format!("unknown preset {v:?} (valid presets: cqn, decqn)"),
            )
        })?,
    };
    let defaults = serde_yaml::to_value(CqnConfig::preset(preset)).expect("config serialises");
    if let serde_yaml::Value::Mapping(d) = defaults {
        for (k, v) in d {
            map.entry(k).or_insert(v);
        }
    }
    Ok(serde_yaml::Value::Mapping(map))
}
