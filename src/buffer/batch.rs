//! A sampled minibatch: plain f32 arrays, row-major, turned into tensors at one boundary.

/// `B` transitions. Goals in `desired_goal` are the (possibly relabelled) goals the learner
/// conditions on for both `obs` and `next_obs`; `reward` and `done` are computed for them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batch {
    pub size: usize,
    pub obs_dim: usize,
    pub goal_dim: usize,
    pub action_dim: usize,
    /// B x obs_dim
    pub obs: Vec<f32>,
    /// B x action_dim
    pub action: Vec<f32>,
    /// B
    pub reward: Vec<f32>,
    /// B x obs_dim
    pub next_obs: Vec<f32>,
    /// B x goal_dim
    pub desired_goal: Vec<f32>,
    /// B; 1 when the transition ends the episode for a reason other than the time limit.
    pub done: Vec<f32>,
    /// B; importance-sampling weights (all 1 unless PER applies them).
    pub weights: Vec<f32>,
    /// B; buffer slots, for priority updates.
    pub indices: Vec<usize>,
    /// B; whether the goal was relabelled by HER.
    pub relabelled: Vec<bool>,
}
