//! The goal space shared by the env's reward and hindsight relabelling.

use serde::{Deserialize, Serialize};

/// Success is `||achieved - desired||_2 <= eps`; the sparse reward is 1 on success, else 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalSpace {
    pub dim: usize,
    pub eps: f64,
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
        if self.is_success(achieved, desired) {
            1.0
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_is_inclusive() {
        let g = GoalSpace { dim: 2, eps: 0.625 };
        assert_eq!(g.compute_reward(&[0.0, 0.0], &[0.375, 0.5]), 1.0);
        assert_eq!(g.compute_reward(&[0.0, 0.0], &[0.375, 0.51]), 0.0);
    }
}
