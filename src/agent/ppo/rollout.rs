//! A PPO rollout: the transitions collected between updates, its advantage estimates and its
//! encoding in checkpoints.

use crate::store::codec::{Dec, Enc};

/// Generalised advantage estimates and value targets of a rollout.
///
/// `next_values[t]` is V(s_{t+1}), already 0 where the episode terminated; `episode_ends[t]`
/// marks any episode end (terminated or truncated), where the recursion restarts.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    next_values: &[f32],
    episode_ends: &[bool],
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len();
    assert!(
        values.len() == n && next_values.len() == n && episode_ends.len() == n,
        "gae: every input needs one value per step"
    );
    let mut adv = vec![0f32; n];
    let mut next_adv = 0.0f64;
    for t in (0..n).rev() {
        let delta =
            f64::from(rewards[t]) + gamma * f64::from(next_values[t]) - f64::from(values[t]);
        let carry = if episode_ends[t] { 0.0 } else { next_adv };
        next_adv = delta + gamma * lambda * carry;
        adv[t] = next_adv as f32;
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

/// The transitions of the rollout being collected.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rollout {
    /// T x D (normalised at collection time).
    pub inputs: Vec<f32>,
    /// T x A, the unclipped samples.
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    pub rewards: Vec<f32>,
    /// V(s_{t+1}); 0 where the episode terminated.
    pub next_values: Vec<f32>,
    /// Terminated or truncated.
    pub episode_ends: Vec<bool>,
}

impl Rollout {
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    pub(super) fn clear(&mut self) {
        self.inputs.clear();
        self.actions.clear();
        self.log_probs.clear();
        self.values.clear();
        self.rewards.clear();
        self.next_values.clear();
        self.episode_ends.clear();
    }

    pub(super) fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new();
        let ends: Vec<u64> = self.episode_ends.iter().map(|&b| u64::from(b)).collect();
        e.f32s(&self.inputs)
            .f32s(&self.actions)
            .f32s(&self.log_probs)
            .f32s(&self.values)
            .f32s(&self.rewards)
            .f32s(&self.next_values)
            .u64s(&ends);
        e.finish()
    }

    pub(super) fn decode(
        bytes: &[u8],
        input_dim: usize,
        action_dim: usize,
    ) -> Result<Rollout, String> {
        let mut d = Dec::new(bytes, "ppo rollout");
        let r = Rollout {
            inputs: d.f32s()?,
            actions: d.f32s()?,
            log_probs: d.f32s()?,
            values: d.f32s()?,
            rewards: d.f32s()?,
            next_values: d.f32s()?,
            episode_ends: d.u64s()?.into_iter().map(|v| v != 0).collect(),
        };
        d.finish()?;
        r.check(input_dim, action_dim)?;
        Ok(r)
    }

    pub(super) fn check(&self, input_dim: usize, action_dim: usize) -> Result<(), String> {
        let n = self.len();
        for (name, len, want) in [
            ("inputs", self.inputs.len(), n * input_dim),
            ("actions", self.actions.len(), n * action_dim),
            ("log_probs", self.log_probs.len(), n),
            ("values", self.values.len(), n),
            ("next_values", self.next_values.len(), n),
            ("episode_ends", self.episode_ends.len(), n),
        ] {
            if len != want {
                return Err(format!(
                    "rollout.{name} has {len} values, expected {want} for {n} steps"
                ));
            }
        }
        Ok(())
    }
}
