//! The goal space shared by the env's reward and hindsight relabelling.

use serde::{Deserialize, Serialize};

/// Success is `||achieved - desired||_2 <= eps`; the sparse reward is 1 on success, else 0
/// (`Reward::ZeroOne`, the default), or 0 on success, else -1 (`Reward::MinusOneZero`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalSpace {
    pub dim: usize,
    pub eps: f64,
    /// The sparse reward's two values.
    #[serde(default, skip_serializing_if = "Reward::is_default")]
    pub reward: Reward,
}

/// The two values of the sparse reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reward {
    /// 1 on success, 0 otherwise (panda-rl's convention and the default).
    #[default]
    ZeroOne,
    /// 0 on success, -1 otherwise (gymnasium-robotics' Fetch convention).
    MinusOneZero,
}

impl Reward {
    pub fn is_default(&self) -> bool {
        *self == Reward::default()
    }

    /// The reward of a step that succeeds (`true`) or does not.
    pub fn value(&self, success: bool) -> f32 {
        match (self, success) {
            (Reward::ZeroOne, true) => 1.0,
            (Reward::ZeroOne, false) => 0.0,
            (Reward::MinusOneZero, true) => 0.0,
            (Reward::MinusOneZero, false) => -1.0,
        }
    }
}

impl GoalSpace {
    /// Euclidean distance, accumulated in f64.
    pub fn distance(&self, achieved: &[f32], desired: &[f32]) -> f64 {
        debug_assert_eq!(achieved.len(), self.dim);
        debug_assert_eq!(desired.len(), self.dim);
        achieved
            .iter()
            .zip(desired)
            .map(|(&a, &d)| {
                let e = f64::from(a) - f64::from(d);
                e * e
            })
            .sum::<f64>()
            .sqrt()
    }

    pub fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        self.distance(achieved, desired) <= self.eps
    }

    /// The env's reward function; HER uses the same one.
    pub fn compute_reward(&self, achieved: &[f32], desired: &[f32]) -> f32 {
        self.reward.value(self.is_success(achieved, desired))
    }

    /// A goal space of `dim` dims with threshold `eps` and the default reward (1/0).
    pub const fn new(dim: usize, eps: f64) -> GoalSpace {
        GoalSpace {
            dim,
            eps,
            reward: Reward::ZeroOne,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_is_inclusive() {
        let g = GoalSpace::new(2, 0.625);
        assert_eq!(g.compute_reward(&[0.0, 0.0], &[0.375, 0.5]), 1.0);
        assert_eq!(g.compute_reward(&[0.0, 0.0], &[0.375, 0.51]), 0.0);
        let n = GoalSpace {
            reward: Reward::MinusOneZero,
            ..g
        };
        assert_eq!(n.compute_reward(&[0.0, 0.0], &[0.375, 0.5]), 0.0);
        assert_eq!(n.compute_reward(&[0.0, 0.0], &[0.375, 0.51]), -1.0);
    }
}
