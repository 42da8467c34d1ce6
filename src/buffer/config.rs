//! Buffer settings: plain serde structs with defaults, validated before any work starts.

use super::BufferError;
use serde::{Deserialize, Serialize};

/// The replay buffer of a run. YAML example:
///
/// ```yaml
/// capacity: 500000
/// per: { alpha: 0.6, beta0: 0.4, beta_schedule: linear, beta_horizon: 3000 }
/// her: { strategy: future, k: 4 }
/// ```
///
/// `per` absent means uniform sampling; `per: {}` is PER with the PER paper's defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BufferConfig {
    /// Rows of the ring. An episode of L steps uses L + 1 rows (its L + 1 states), so a full
    /// buffer of 200-step episodes holds 200/201 of `capacity` transitions.
    #[serde(default = "default_capacity")]
    pub capacity: usize,
    /// Prioritized replay; `None` samples uniformly.
    #[serde(default)]
    pub per: Option<PerConfig>,
    #[serde(default)]
    pub her: HerConfig,
}

fn default_capacity() -> usize {
    500_000
}

impl Default for BufferConfig {
    fn default() -> Self {
        BufferConfig {
            capacity: default_capacity(),
            per: None,
            her: HerConfig::default(),
        }
    }
}

/// Proportional prioritized replay (Schaul et al. 2016).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerConfig {
    /// P(i) = p_i^alpha / sum_k p_k^alpha.
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    /// Importance-sampling exponent at progress 0.
    #[serde(default = "default_beta0")]
    pub beta0: f64,
    #[serde(default)]
    pub beta_schedule: BetaSchedule,
    /// Progress (in the caller's units, e.g. episodes) at which beta reaches 1.
    #[serde(default = "default_beta_horizon")]
    pub beta_horizon: u64,
    /// Number of equal increments of the `stepped` schedule; number of values of the
    /// `authors_linspace` one.
    #[serde(default = "default_beta_steps")]
    pub beta_steps: u64,
    /// p_i = |td error| + eps.
    #[serde(default = "default_eps")]
    pub eps: f64,
    /// Whether `Batch.weights` carry the IS weights (PER paper) or are all 1 (the seed
    /// paper's authors computed them but did not apply them).
    #[serde(default = "default_true")]
    pub apply_is_weights: bool,
}

fn default_alpha() -> f64 {
    0.6
}
fn default_beta0() -> f64 {
    0.4
}
fn default_beta_horizon() -> u64 {
    3000
}
fn default_beta_steps() -> u64 {
    10
}
fn default_eps() -> f64 {
    1e-6
}
fn default_true() -> bool {
    true
}

impl Default for PerConfig {
    fn default() -> Self {
        PerConfig {
            alpha: default_alpha(),
            beta0: default_beta0(),
            beta_schedule: BetaSchedule::default(),
            beta_horizon: default_beta_horizon(),
            beta_steps: default_beta_steps(),
            eps: default_eps(),
            apply_is_weights: true,
        }
    }
}

/// How beta moves from `beta0` to 1 as progress goes from 0 to `beta_horizon`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaSchedule {
    /// beta0 + (1 - beta0) * min(1, progress / horizon) (PER paper).
    #[default]
    Linear,
    /// beta0 + (1 - beta0) * min(steps, floor(steps * progress / horizon)) / steps: beta rises
    /// by (1 - beta0) / steps after each 1/steps of the horizon and is 1 from the horizon on
    /// (the seed paper's authors: 0.4 to 1 in 10 steps over training).
    Stepped,
    /// The seed paper's authors' buffer (SreehariRamMohan/rainbow_RBFDQN,
    /// `common/buffer_class.py`): beta steps through `linspace(beta0, 1, steps)`, moving to the
    /// next value after each 1/steps of the horizon, so it is 1 from (steps - 1)/steps of the
    /// horizon on (90% for 10 steps): beta0 + (1 - beta0) * min(steps - 1,
    /// floor(steps * progress / horizon)) / (steps - 1). One step is beta0 throughout.
    AuthorsLinspace,
    /// beta0 throughout.
    Constant,
}

impl PerConfig {
    /// Beta at `progress`.
    pub fn beta(&self, progress: u64) -> f64 {
        let h = self.beta_horizon.max(1);
        let frac = match self.beta_schedule {
            BetaSchedule::Linear => (progress.min(h) as f64) / h as f64,
            BetaSchedule::Stepped => {
                let steps = self.beta_steps.max(1);
                let done = (u128::from(progress) * u128::from(steps) / u128::from(h))
                    .min(u128::from(steps)) as f64;
                done / steps as f64
            }
            BetaSchedule::AuthorsLinspace => {
                let steps = self.beta_steps.max(1);
                if steps == 1 {
                    0.0
                } else {
                    let index = (u128::from(progress) * u128::from(steps) / u128::from(h))
                        .min(u128::from(steps - 1)) as f64;
                    index / (steps - 1) as f64
                }
            }
            BetaSchedule::Constant => 0.0,
        };
        self.beta0 + (1.0 - self.beta0) * frac
    }
}

/// Hindsight relabelling at sample time (Andrychowicz et al. 2017).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HerConfig {
    #[serde(default)]
    pub strategy: HerStrategy,
    /// Relabelled goals per real one: a sample is relabelled with probability k / (1 + k)
    /// (`final_future`: (1 + k) / (2 + k), see [`HerStrategy::FinalFuture`]).
    #[serde(default = "default_k")]
    pub k: u32,
    /// What `done` a relabelled transition gets (written into run.yaml only when not the
    /// default, so older runs' specs are unchanged).
    #[serde(default, skip_serializing_if = "RelabelledDone::is_default")]
    pub relabelled_done: RelabelledDone,
}

fn default_k() -> u32 {
    4
}

impl Default for HerConfig {
    fn default() -> Self {
        HerConfig {
            strategy: HerStrategy::None,
            k: default_k(),
            relabelled_done: RelabelledDone::default(),
        }
    }
}

/// The `done` flag of a transition relabelled with another goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RelabelledDone {
    /// Terminal when the transition reaches the relabelled goal (its reward is the success
    /// reward): the default, as if the episode had been played for that goal.
    #[default]
    Success,
    /// The env's own flag, kept: terminal only where the env terminated the episode (its last
    /// step, on success with the real goal), whatever the new goal; time limits are not
    /// terminal. stable-baselines3's `HerReplayBuffer` does this.
    Env,
}

impl RelabelledDone {
    pub fn is_default(&self) -> bool {
        *self == RelabelledDone::default()
    }
}

/// Where a relabelled goal comes from. A transition at step t of an episode of L steps
/// (t in 0..L) has next achieved goals ag'_0 .. ag'_{L-1}.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HerStrategy {
    /// No relabelling.
    #[default]
    None,
    /// With probability k/(1+k): ag'_{L-1}, the episode's last achieved goal.
    Final,
    /// With probability k/(1+k): ag'_j, j uniform in [t, L-1].
    Future,
    /// With probability k/(1+k): ag'_j, j uniform in [0, L-1].
    Episode,
    /// The seed paper's "final plus k future goals": its authors stored, per real transition,
    /// one copy relabelled with the final goal and k copies with future goals, then sampled
    /// uniformly. Sampling the same mixture at sample time: the real goal with probability
    /// 1/(2+k), the final goal with probability 1/(2+k), a future goal with probability
    /// k/(2+k) (k = 4: 1/6, 1/6, 2/3; relabelled fraction 5/6).
    FinalFuture,
}

/// How one sampled transition gets its goal, as probabilities (real, final, future, episode).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelabelMix {
    pub real: f64,
    pub final_goal: f64,
    pub future: f64,
    pub episode: f64,
}

impl HerConfig {
    pub fn mix(&self) -> RelabelMix {
        let k = f64::from(self.k);
        let none = RelabelMix {
            real: 1.0,
            final_goal: 0.0,
            future: 0.0,
            episode: 0.0,
        };
        let relabel = k / (1.0 + k);
        match self.strategy {
            HerStrategy::None => none,
            HerStrategy::Final => RelabelMix {
                real: 1.0 - relabel,
                final_goal: relabel,
                ..none
            },
            HerStrategy::Future => RelabelMix {
                real: 1.0 - relabel,
                future: relabel,
                ..none
            },
            HerStrategy::Episode => RelabelMix {
                real: 1.0 - relabel,
                episode: relabel,
                ..none
            },
            HerStrategy::FinalFuture => RelabelMix {
                real: 1.0 / (2.0 + k),
                final_goal: 1.0 / (2.0 + k),
                future: k / (2.0 + k),
                episode: 0.0,
            },
        }
    }

    /// The probability that a sampled transition is relabelled.
    pub fn relabel_fraction(&self) -> f64 {
        1.0 - self.mix().real
    }
}

impl BufferConfig {
    /// Checks every value; errors name the key (under `buffer.`) and what was expected.
    pub fn validate(&self) -> Result<(), BufferError> {
        let bad = |key: &'static str, message: String| Err(BufferError::Invalid { key, message });
        if self.capacity < 2 {
            return bad(
                "capacity",
                format!(
                    "must be at least 2 (an episode of L steps uses L + 1 rows), got {}",
                    self.capacity
                ),
            );
        }
        if self.capacity > u32::MAX as usize {
            return bad(
                "capacity",
                format!("must be at most {}, got {}", u32::MAX, self.capacity),
            );
        }
        if let Some(p) = &self.per {
            if !(0.0..=1.0).contains(&p.alpha) {
                return bad("per.alpha", format!("must be in [0, 1], got {}", p.alpha));
            }
            if !(0.0..=1.0).contains(&p.beta0) {
                return bad("per.beta0", format!("must be in [0, 1], got {}", p.beta0));
            }
            if p.beta_horizon < 1 {
                return bad("per.beta_horizon", "must be at least 1, got 0".into());
            }
            if p.beta_steps < 1 {
                return bad("per.beta_steps", "must be at least 1, got 0".into());
            }
            if !(p.eps.is_finite() && p.eps >= 1e-10) {
                return bad(
                    "per.eps",
                    format!(
                        "must be finite and at least 1e-10 (so every priority is positive), got {}",
                        p.eps
                    ),
                );
            }
        }
        if self.her.k < 1 {
            return bad("her.k", "must be at least 1, got 0".into());
        }
        Ok(())
    }
}
