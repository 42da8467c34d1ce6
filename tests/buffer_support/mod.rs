//! Synthetic goal-conditioned episodes whose values say where they come from.
//!
//! State s of episode e: observation [e, s, 0.5], achieved goal [e, s], action [e, s]. The goal
//! space has eps 0.5, so a goal is reached only when it equals the achieved goal exactly. A
//! successful episode of L steps has desired goal [e, L] (its last transition has reward 1 and
//! is terminated); a failed one has desired goal [-1 - e, -1] (never reached) and ends
//! truncated.
#![allow(dead_code)]

use panda_rl::buffer::Transition;
use panda_rl::buffer::{BufferConfig, Dims, ReplayBuffer};
use panda_rl::env::{GoalObs, GoalSpace};
use panda_rl::rng;

pub const DIMS: Dims = Dims {
    obs: 3,
    goal: 2,
    action: 2,
};

pub const GOAL_SPACE: GoalSpace = GoalSpace::new(2, 0.5);

pub fn buffer(cfg: BufferConfig, seed: u64) -> ReplayBuffer {
    ReplayBuffer::new(cfg, DIMS, GOAL_SPACE, rng::stream(seed, "buffer", 0)).unwrap()
}

pub fn state(e: u64, s: u64, desired: [f32; 2]) -> GoalObs {
    GoalObs {
        observation: vec![e as f32, s as f32, 0.5],
        achieved_goal: vec![e as f32, s as f32],
        desired_goal: desired.to_vec(),
    }
}

pub fn desired(e: u64, len: u64, success: bool) -> [f32; 2] {
    if success {
        [e as f32, len as f32]
    } else {
        [-1.0 - e as f32, -1.0]
    }
}

/// The transition at step s of episode e (of `len` steps).
pub fn push_step(buf: &mut ReplayBuffer, e: u64, s: u64, len: u64, success: bool) {
    let g = desired(e, len, success);
    let obs = state(e, s, g);
    let next = state(e, s + 1, g);
    let last = s + 1 == len;
    let t = Transition {
        obs: &obs,
        action: &[e as f32, s as f32],
        reward: GOAL_SPACE.compute_reward(&next.achieved_goal, &next.desired_goal),
        next_obs: &next,
        terminated: last && success,
        truncated: last && !success,
    };
    buf.push(&t).unwrap();
}

/// Everything the test knows about the episodes it pushed.
#[derive(Default, Clone)]
pub struct Log {
    pub len: Vec<u64>,
    pub success: Vec<bool>,
    /// Absolute row of each episode's first state.
    pub start: Vec<u64>,
    pub rows: u64,
}

impl Log {
    pub fn push_episode(&mut self, buf: &mut ReplayBuffer, len: u64, success: bool) -> u64 {
        let e = self.len.len() as u64;
        for s in 0..len {
            push_step(buf, e, s, len, success);
        }
        buf.end_episode();
        self.len.push(len);
        self.success.push(success);
        self.start.push(self.rows);
        self.rows += len + 1;
        e
    }

    /// Whether every row of episode e is still in a ring of `cap` rows.
    pub fn intact(&self, e: u64, cap: usize) -> bool {
        self.start[e as usize] + cap as u64 >= self.rows
    }

    pub fn intact_transitions(&self, cap: usize) -> u64 {
        (0..self.len.len() as u64)
            .filter(|&e| self.intact(e, cap))
            .map(|e| self.len[e as usize])
            .sum()
    }
}

/// One sampled row decoded: (episode, step, goal, reward, done, relabelled, weight, index).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub episode: u64,
    pub step: u64,
    pub goal: [f32; 2],
    pub reward: f32,
    pub done: f32,
    pub relabelled: bool,
    pub weight: f32,
    pub index: usize,
}

pub fn rows(b: &panda_rl::buffer::Batch) -> Vec<Row> {
    assert_eq!(b.obs.len(), b.size * 3);
    assert_eq!(b.next_obs.len(), b.size * 3);
    assert_eq!(b.action.len(), b.size * 2);
    assert_eq!(b.desired_goal.len(), b.size * 2);
    (0..b.size)
        .map(|i| {
            let o = &b.obs[3 * i..3 * i + 3];
            let n = &b.next_obs[3 * i..3 * i + 3];
            let a = &b.action[2 * i..2 * i + 2];
            assert_eq!(o[2], 0.5);
            assert_eq!((n[0], n[1]), (o[0], o[1] + 1.0), "next_obs follows obs");
            assert_eq!(a, &o[..2], "action belongs to obs");
            Row {
                episode: o[0] as u64,
                step: o[1] as u64,
                goal: [b.desired_goal[2 * i], b.desired_goal[2 * i + 1]],
                reward: b.reward[i],
                done: b.done[i],
                relabelled: b.relabelled[i],
                weight: b.weights[i],
                index: b.indices[i],
            }
        })
        .collect()
}
