//! Replay batches as the learners' tensors, and the error of a batch that does not fit.

use crate::buffer::Batch;
use tch::{Kind, Tensor};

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

/// Checks a batch against a learner's (obs, goal, action) dimensions.
pub fn check_batch(
    learner: &'static str,
    b: &Batch,
    dims: (usize, usize, usize),
) -> Result<(), BatchError> {
    b.check_shape(dims)
        .map_err(|reason| BatchError { learner, reason })
}

impl BatchTensors {
    /// Checks the batch against the learner's dimensions and converts it.
    pub fn new(
        learner: &'static str,
        b: &Batch,
        dims: (usize, usize, usize),
    ) -> Result<BatchTensors, BatchError> {
        check_batch(learner, b, dims)?;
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

/// One input row as a 1 x D tensor.
pub fn row(input: &[f32]) -> Tensor {
    Tensor::of_slice(input).reshape(&[1, input.len() as i64])
}
