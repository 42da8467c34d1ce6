//! PPO's hyperparameters (stable-baselines3's defaults) and their range checks.

use crate::agent::hyperparameters::{
    bad, check_at_least, check_fraction, check_non_negative, check_positive, check_unit,
    check_widths, HyperError, Hyperparameters,
};
use crate::agent::nn::nets::Activation;
use crate::agent::nn::normalizer::NormalizeConfig;
use serde::{Deserialize, Serialize};

/// PPO hyperparameters; defaults are stable-baselines3's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Adam learning rate (constant).
    pub lr: f64,
    /// Transitions per rollout.
    pub n_steps: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Passes over each rollout.
    pub n_epochs: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    /// Probability ratios are clipped to [1 - clip, 1 + clip].
    pub clip_range: f64,
    /// Value clipping around the rollout's values (`null`: none, SB3's default).
    pub clip_range_vf: Option<f64>,
    /// Advantages normalised to mean 0, std 1 within each minibatch.
    pub normalize_advantage: bool,
    pub ent_coef: f64,
    pub vf_coef: f64,
    /// Joint L2 norm the gradients are clipped to.
    pub max_grad_norm: f64,
    /// Hidden widths of the policy network.
    pub pi_net: Vec<usize>,
    /// Hidden widths of the value network.
    pub vf_net: Vec<usize>,
    pub activation: Activation,
    /// Orthogonal init (else PyTorch's default).
    pub ortho_init: bool,
    /// Initial value of the state-independent log std.
    pub log_std_init: f64,
    pub adam_eps: f64,
    /// Running mean/std normalisation of observation ++ desired goal (VecNormalize's rules,
    /// see [`crate::agent::nn::normalizer`]).
    pub normalize: NormalizeConfig,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            lr: 3e-4,
            n_steps: 2048,
            batch_size: 64,
            n_epochs: 10,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            clip_range_vf: None,
            normalize_advantage: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            pi_net: vec![64, 64],
            vf_net: vec![64, 64],
            activation: Activation::Tanh,
            ortho_init: true,
            log_std_init: 0.0,
            adam_eps: 1e-5,
            normalize: NormalizeConfig::default(),
        }
    }
}

impl Hyperparameters for PpoConfig {
    fn validate(&self) -> Result<(), HyperError> {
        check_positive("lr", self.lr)?;
        check_at_least("n_steps", self.n_steps, 1)?;
        check_at_least(
            "batch_size",
            self.batch_size,
            if self.normalize_advantage { 2 } else { 1 },
        )
        .map_err(|e| HyperError {
            message: format!("{} (advantage normalisation needs 2)", e.message),
            ..e
        })?;
        if self.batch_size > self.n_steps {
            return Err(bad(
                "batch_size",
                format!(
                    "must be at most n_steps ({}), got {}",
                    self.n_steps, self.batch_size
                ),
            ));
        }
        check_at_least("n_epochs", self.n_epochs, 1)?;
        check_fraction("gamma", self.gamma)?;
        check_unit("gae_lambda", self.gae_lambda)?;
        check_positive("clip_range", self.clip_range)?;
        if let Some(c) = self.clip_range_vf {
            check_positive("clip_range_vf", c)?;
        }
        check_non_negative("ent_coef", self.ent_coef)?;
        check_non_negative("vf_coef", self.vf_coef)?;
        check_positive("max_grad_norm", self.max_grad_norm)?;
        check_widths("pi_net", &self.pi_net)?;
        check_widths("vf_net", &self.vf_net)?;
        if !self.log_std_init.is_finite() {
            return Err(bad(
                "log_std_init",
                format!("must be a finite number, got {}", self.log_std_init),
            ));
        }
        check_positive("adam_eps", self.adam_eps)?;
        check_positive("normalize.clip", self.normalize.clip)?;
        Ok(())
    }
}
