//! TD3's hyperparameters: their defaults and range checks.

use crate::agent::hyperparameters::{
    check_at_least, check_fraction, check_non_negative, check_positive, check_widths, HyperError,
    Hyperparameters,
};
use serde::{Deserialize, Serialize};

/// Replay capacity unless `buffer.capacity` says otherwise (SB3: 1e6).
pub const DEFAULT_CAPACITY: usize = 1_000_000;

/// TD3 hyperparameters; defaults are stable-baselines3's (>= 2.3) plus the TD3 paper's
/// exploration noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    /// Adam learning rate of actor and critics.
    pub lr: f64,
    pub gamma: f64,
    /// Polyak coefficient of the target updates.
    pub tau: f64,
    pub batch_size: usize,
    /// Uniform random actions for this many env steps; updates start once the buffer holds
    /// this many transitions.
    pub learning_starts: usize,
    /// Every `train_freq` env steps, `gradient_steps` updates.
    pub train_freq: usize,
    pub gradient_steps: usize,
    /// Actor and target updates every this many critic updates.
    pub policy_delay: usize,
    /// Std of the target policy smoothing noise.
    pub target_policy_noise: f64,
    /// The smoothing noise is clipped to [-clip, clip].
    pub target_noise_clip: f64,
    /// Std of the Gaussian exploration noise (0: none, as SB3's default).
    pub exploration_noise: f64,
    /// Hidden widths of actor and critics.
    pub net_arch: Vec<usize>,
    pub n_critics: usize,
    pub adam_eps: f64,
}

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            lr: 1e-3,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            learning_starts: 100,
            train_freq: 1,
            gradient_steps: 1,
            policy_delay: 2,
            target_policy_noise: 0.2,
            target_noise_clip: 0.5,
            exploration_noise: 0.1,
            net_arch: vec![400, 300],
            n_critics: 2,
            adam_eps: 1e-8,
        }
    }
}

impl Hyperparameters for Td3Config {
    fn validate(&self) -> Result<(), HyperError> {
        check_positive("lr", self.lr)?;
        check_fraction("gamma", self.gamma)?;
        check_fraction("tau", self.tau)?;
        check_at_least("batch_size", self.batch_size, 1)?;
        check_at_least("train_freq", self.train_freq, 1)?;
        check_at_least("policy_delay", self.policy_delay, 1)?;
        check_non_negative("target_policy_noise", self.target_policy_noise)?;
        check_non_negative("target_noise_clip", self.target_noise_clip)?;
        check_non_negative("exploration_noise", self.exploration_noise)?;
        check_widths("net_arch", &self.net_arch)?;
        check_at_least("n_critics", self.n_critics, 1)?;
        check_positive("adam_eps", self.adam_eps)?;
        Ok(())
    }
}
