//! SAC's hyperparameters: their defaults and range checks.

use crate::agent::hyperparameters::{
    bad, check_at_least, check_fraction, check_positive, check_widths, HyperError, Hyperparameters,
};
use crate::agent::nn::gaussian::SquashCorrection;
use serde::{Deserialize, Serialize};

/// Replay capacity unless `buffer.capacity` says otherwise (SB3: 1e6).
pub const DEFAULT_CAPACITY: usize = 1_000_000;

/// The word `auto` in a config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Auto {
    Auto,
}

/// `auto` or a number.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AutoOr {
    Auto(Auto),
    Value(f64),
}

/// SAC hyperparameters; defaults are stable-baselines3's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Adam learning rate of actor, critics and entropy coefficient.
    pub lr: f64,
    pub gamma: f64,
    pub tau: f64,
    pub batch_size: usize,
    /// Uniform random actions for this many env steps; updates start once the buffer holds
    /// this many transitions.
    pub learning_starts: usize,
    pub train_freq: usize,
    pub gradient_steps: usize,
    /// Hidden widths of actor trunk and critics.
    pub net_arch: Vec<usize>,
    pub n_critics: usize,
    /// `auto`: alpha is learned, starting at `ent_coef_init`; a number: alpha fixed at it.
    pub ent_coef: AutoOr,
    pub ent_coef_init: f64,
    /// `auto`: -dim(A).
    pub target_entropy: AutoOr,
    /// Targets move every this many updates.
    pub target_update_interval: usize,
    pub log_std_min: f64,
    pub log_std_max: f64,
    pub adam_eps: f64,
    /// The log-density's tanh correction (run.yaml holds it only when not the default).
    #[serde(skip_serializing_if = "SquashCorrection::is_default")]
    pub squash_correction: SquashCorrection,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            lr: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            learning_starts: 100,
            train_freq: 1,
            gradient_steps: 1,
            net_arch: vec![256, 256],
            n_critics: 2,
            ent_coef: AutoOr::Auto(Auto::Auto),
            ent_coef_init: 1.0,
            target_entropy: AutoOr::Auto(Auto::Auto),
            target_update_interval: 1,
            log_std_min: -20.0,
            log_std_max: 2.0,
            adam_eps: 1e-8,
            squash_correction: SquashCorrection::Exact,
        }
    }
}

impl Hyperparameters for SacConfig {
    fn validate(&self) -> Result<(), HyperError> {
        check_positive("lr", self.lr)?;
        check_fraction("gamma", self.gamma)?;
        check_fraction("tau", self.tau)?;
        check_at_least("batch_size", self.batch_size, 1)?;
        check_at_least("train_freq", self.train_freq, 1)?;
        check_widths("net_arch", &self.net_arch)?;
        check_at_least("n_critics", self.n_critics, 1)?;
        if let AutoOr::Value(v) = self.ent_coef {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(
                    "ent_coef",
                    format!("must be `auto` or a finite number >= 0, got {v}"),
                ));
            }
        }
        check_positive("ent_coef_init", self.ent_coef_init)?;
        if let AutoOr::Value(v) = self.target_entropy {
            if !v.is_finite() {
                return Err(bad(
                    "target_entropy",
                    format!("must be `auto` or a finite number, got {v}"),
                ));
            }
        }
        check_at_least("target_update_interval", self.target_update_interval, 1)?;
        if !(self.log_std_min.is_finite()
            && self.log_std_max.is_finite()
            && self.log_std_min < self.log_std_max)
        {
            return Err(bad(
                "log_std_max",
                format!(
                    "log_std_min ({}) must be below log_std_max ({}), both finite",
                    self.log_std_min, self.log_std_max
                ),
            ));
        }
        check_positive("adam_eps", self.adam_eps)?;
        Ok(())
    }
}
