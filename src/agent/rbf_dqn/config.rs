//! RBF-DQN's hyperparameters: their defaults and range checks.

use crate::agent::hyperparameters::{bad, HyperError, Hyperparameters};
use crate::agent::nn::layers::Precision;
use serde::{Deserialize, Serialize};

/// The buffer holds 500k rows unless told otherwise (the seed paper's co-authors' setting).
pub const DEFAULT_CAPACITY: usize = 500_000;

/// How training actions explore.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exploration {
    /// Uniform random action with probability epsilon = 1 / episode^(1/p), else greedy.
    EpsilonGreedy,
    /// Greedy action plus N(0, noise_std^2) per dimension, clipped to the action bound.
    Gaussian,
}

/// The optimizer of both heads (each head keeps its own learning rate).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerKind {
    /// RMSprop (alpha `rmsprop_alpha`, eps `rmsprop_eps`), as Asadi et al.'s first code.
    Rmsprop,
    /// Adam (betas 0.9, 0.999, eps `adam_eps`), as the later hyperparameter files of the
    /// authors' code (`optimizer,Adam` in SreehariRamMohan/rainbow_RBFDQN
    /// `rbf_hyper_parameters/Drawer.hyper`).
    Adam,
}

/// The per-transition TD loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdLoss {
    /// (Q - y)^2, as the authors' code (MSE).
    Squared,
    /// Huber: 0.5 d^2 for |d| <= huber_delta, else huber_delta (|d| - huber_delta / 2).
    Huber,
}

/// RBF-DQN hyperparameters. Defaults: see README ("Learners") and `configs/ablation.yaml` for
/// where each comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RbfDqnConfig {
    /// Number of centroids N.
    pub num_centroids: usize,
    /// RBF temperature (fixed).
    pub beta: f64,
    /// Learning rate of the value head.
    pub lr: f64,
    /// Learning rate of the location head.
    pub lr_location: f64,
    pub optimizer: OptimizerKind,
    pub rmsprop_alpha: f64,
    pub rmsprop_eps: f64,
    pub adam_eps: f64,
    pub gamma: f64,
    /// Polyak coefficient of the target update after every gradient step.
    pub tau: f64,
    /// Dropout probability on the location head's hidden layers (training only).
    pub dropout: f64,
    /// Hidden widths of the value head.
    pub value_hidden: Vec<usize>,
    /// Hidden widths of the location head.
    pub location_hidden: Vec<usize>,
    /// Centroids are tanh(...) times this bound; random actions are uniform in [-bound, bound].
    pub action_bound: f64,
    pub exploration: Exploration,
    /// p in epsilon = 1 / episode^(1/p).
    pub epsilon_power: f64,
    /// Standard deviation of the Gaussian exploration variant.
    pub noise_std: f64,
    /// Online net picks the best centroid of s', target net evaluates it.
    pub double_q: bool,
    /// Value head as state value plus mean-subtracted centroid advantages.
    pub dueling: bool,
    /// Gradient steps after each training episode.
    pub updates_per_episode: usize,
    pub batch_size: usize,
    /// Updates start once the buffer holds this many transitions.
    pub learning_starts: usize,
    /// Number format of the layer products in training (online and target nets): f32, or
    /// bf16 inputs and weights with f32 accumulation (f32 master weights, optimizer state,
    /// kernel and TD target). Acting always runs in f32.
    pub precision: Precision,
    pub loss: TdLoss,
    /// Where the Huber loss turns linear.
    pub huber_delta: f64,
    /// Clip both heads' joint gradient norm to this before each step (null: no clipping).
    pub max_grad_norm: Option<f64>,
}

impl Default for RbfDqnConfig {
    fn default() -> Self {
        RbfDqnConfig {
            num_centroids: 500,
            beta: 0.05,
            lr: 1e-5,
            lr_location: 5e-6,
            optimizer: OptimizerKind::Rmsprop,
            rmsprop_alpha: 0.99,
            rmsprop_eps: 1e-8,
            adam_eps: 1e-8,
            gamma: 0.99,
            tau: 0.005,
            dropout: 0.4,
            value_hidden: vec![512, 512, 512],
            location_hidden: vec![512],
            action_bound: 1.0,
            exploration: Exploration::EpsilonGreedy,
            epsilon_power: 5.0,
            noise_std: 0.1,
            double_q: false,
            dueling: false,
            updates_per_episode: 1000,
            batch_size: 256,
            learning_starts: 256,
            precision: Precision::F32,
            loss: TdLoss::Squared,
            huber_delta: 1.0,
            max_grad_norm: None,
        }
    }
}

impl Hyperparameters for RbfDqnConfig {
    /// Checks every value; the error names the key and the accepted range.
    fn validate(&self) -> Result<(), HyperError> {
        let positive = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, format!("must be a finite number > 0, got {v}")))
            }
        };
        if self.num_centroids < 1 {
            return Err(bad("num_centroids", "must be at least 1, got 0".into()));
        }
        positive("beta", self.beta)?;
        positive("huber_delta", self.huber_delta)?;
        if let Some(m) = self.max_grad_norm {
            positive("max_grad_norm", m)?;
        }
        positive("lr", self.lr)?;
        positive("lr_location", self.lr_location)?;
        if !(0.0..1.0).contains(&self.rmsprop_alpha) {
            return Err(bad(
                "rmsprop_alpha",
                format!("must be in [0, 1), got {}", self.rmsprop_alpha),
            ));
        }
        positive("rmsprop_eps", self.rmsprop_eps)?;
        positive("adam_eps", self.adam_eps)?;
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(bad(
                "gamma",
                format!("must be in (0, 1], got {}", self.gamma),
            ));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(bad("tau", format!("must be in (0, 1], got {}", self.tau)));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(bad(
                "dropout",
                format!("must be in [0, 1), got {}", self.dropout),
            ));
        }
        for (key, sizes) in [
            ("value_hidden", &self.value_hidden),
            ("location_hidden", &self.location_hidden),
        ] {
            if let Some(i) = sizes.iter().position(|&h| h == 0) {
                return Err(bad(
                    key,
                    format!("layer {i} has width 0; widths must be >= 1"),
                ));
            }
        }
        positive("action_bound", self.action_bound)?;
        positive("epsilon_power", self.epsilon_power)?;
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(bad(
                "noise_std",
                format!("must be a finite number >= 0, got {}", self.noise_std),
            ));
        }
        if self.batch_size < 1 {
            return Err(bad("batch_size", "must be at least 1, got 0".into()));
        }
        Ok(())
    }
}
