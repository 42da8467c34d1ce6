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

impl Batch {
    /// Checks that the batch is non-empty, has the learner's (obs, goal, action) dims, and that
    /// every array has B rows of them (weights may be absent).
    pub fn check_shape(&self, dims: (usize, usize, usize)) -> Result<(), String> {
        if self.size == 0 {
            return Err("empty batch".into());
        }
        let own = (self.obs_dim, self.goal_dim, self.action_dim);
        if own != dims {
            return Err(format!(
                "batch dims (obs {}, goal {}, action {}) do not match the learner's \
                 (obs {}, goal {}, action {})",
                own.0, own.1, own.2, dims.0, dims.1, dims.2
            ));
        }
        let n = self.size;
        for (name, len, want) in [
            ("obs", self.obs.len(), n * self.obs_dim),
            ("next_obs", self.next_obs.len(), n * self.obs_dim),
            ("desired_goal", self.desired_goal.len(), n * self.goal_dim),
            ("action", self.action.len(), n * self.action_dim),
            ("reward", self.reward.len(), n),
            ("done", self.done.len(), n),
        ] {
            if len != want {
                return Err(format!("batch.{name} has {len} values, expected {want}"));
            }
        }
        if !self.weights.is_empty() && self.weights.len() != n {
            return Err(format!(
                "batch.weights has {} values, expected {n} (or none)",
                self.weights.len()
            ));
        }
        Ok(())
    }
}
