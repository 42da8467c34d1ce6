//! The replay buffer: a ring of states, episodes over it, uniform or prioritized sampling and
//! hindsight relabelling at sample time.
//!
//! Storage. The ring holds *states*, one per row: observation and achieved goal, plus the action
//! taken from that state. An episode of L steps occupies L + 1 consecutive rows (its states
//! s_0 .. s_L; the action slot of the last row is unused). Transition t of the episode is
//! (row t, action of row t, row t + 1), so the next observation and next achieved goal are never
//! stored twice. What is derived rather than stored: the reward, `compute_reward(next achieved
//! goal, desired goal)` by the env's contract (checked on every push); the desired goal, one per
//! episode (an episode's goal is fixed; checked on every push); `done`, from the episode's end
//! flags. Rows are addressed by an absolute position (rows ever written); the ring slot is the
//! position modulo the capacity.
//!
//! Episodes. Only completed episodes ([`ReplayBuffer::end_episode`]) are sampled. Writing a row
//! over any row of an episode drops that whole episode, so a partly overwritten episode is never
//! sampled and every HER goal comes from intact rows of the same episode.

use super::config::{BufferConfig, HerStrategy};
use super::tree::PriorityTree;
use super::BufferError;
use crate::buffer::Transition;
use crate::env::{GoalSpace, TaskInfo};
use crate::rng::Rng;
use std::collections::VecDeque;

mod sampling;

/// Sizes of a task's observation, goal and action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    pub obs: usize,
    pub goal: usize,
    pub action: usize,
}

impl Dims {
    pub fn of(info: &TaskInfo) -> Dims {
        Dims {
            obs: info.obs_dim,
            goal: info.goal_dim,
            action: info.action_dim,
        }
    }

    /// Bytes of one row: observation, achieved goal and action, f32 each.
    pub fn row_bytes(&self) -> usize {
        4 * (self.obs + self.goal + self.action)
    }
}

/// A completed episode. Positions are absolute rows.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Episode {
    /// Row of s_0.
    pub start: u64,
    /// Transitions (the episode uses `len + 1` rows).
    pub len: u64,
    /// Transitions of all episodes completed before this one (a running index for uniform
    /// sampling over the live episodes).
    pub before: u64,
    pub terminated: bool,
    pub truncated: bool,
}

/// The episode being pushed.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct OpenEpisode {
    pub start: u64,
    pub len: u64,
    pub desired: Vec<f32>,
    pub terminated: bool,
    pub truncated: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub(super) struct PerState {
    /// Leaf per ring slot: p^alpha for a sampleable transition, 0 otherwise.
    pub tree: PriorityTree,
    /// The largest priority p = |td| + eps seen so far (1 initially); new transitions get it.
    pub max_priority: f64,
}

/// Replay storage with uniform or prioritized sampling and HER; see the module docs.
#[derive(Clone, PartialEq)]
pub struct ReplayBuffer {
    pub(super) cfg: BufferConfig,
    pub(super) dims: Dims,
    pub(super) goal_space: GoalSpace,
    pub(super) cap: usize,
    pub(super) obs: Vec<f32>,
    pub(super) achieved: Vec<f32>,
    pub(super) action: Vec<f32>,
    /// Rows ever written (the next row's absolute position).
    pub(super) written: u64,
    /// Live completed episodes, oldest first.
    pub(super) episodes: VecDeque<Episode>,
    /// Desired goal of each live episode, `dims.goal` values each, same order.
    pub(super) desired: VecDeque<f32>,
    pub(super) open: Option<OpenEpisode>,
    /// Transitions of all episodes ever completed.
    pub(super) completed_transitions: u64,
    pub(super) per: Option<PerState>,
    /// The caller's progress counter for the beta schedule.
    pub(super) progress: u64,
    pub(super) rng: Rng,
}

impl std::fmt::Debug for ReplayBuffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplayBuffer")
            .field("capacity", &self.cap)
            .field("dims", &self.dims)
            .field("transitions", &self.len())
            .field("episodes", &self.episodes.len())
            .field("rows_written", &self.written)
            .field("open_episode_steps", &self.open.as_ref().map(|o| o.len))
            .field("per", &self.per.is_some())
            .field("her", &self.cfg.her.strategy)
            .finish()
    }
}

impl ReplayBuffer {
    /// An empty buffer. `rng` is the buffer's own generator (derive it from the run seed with
    /// `rng::stream(seed, "buffer", 0)`); every sample draws from it.
    pub fn new(
        cfg: BufferConfig,
        dims: Dims,
        goal_space: GoalSpace,
        rng: Rng,
    ) -> Result<ReplayBuffer, BufferError> {
        cfg.validate()?;
        if dims.obs == 0 || dims.goal == 0 || dims.action == 0 {
            return Err(BufferError::Config(format!(
                "observation, goal and action sizes must be at least 1, got {}, {}, {}",
                dims.obs, dims.goal, dims.action
            )));
        }
        if dims.goal != goal_space.dim {
            return Err(BufferError::Config(format!(
                "goal size {} does not match the goal space's dimension {}",
                dims.goal, goal_space.dim
            )));
        }
        let cap = cfg.capacity;
        let per = cfg.per.as_ref().map(|_| PerState {
            tree: PriorityTree::new(cap),
            max_priority: 1.0,
        });
        Ok(ReplayBuffer {
            obs: vec![0.0; cap * dims.obs],
            achieved: vec![0.0; cap * dims.goal],
            action: vec![0.0; cap * dims.action],
            cap,
            dims,
            goal_space,
            written: 0,
            episodes: VecDeque::new(),
            desired: VecDeque::new(),
            open: None,
            completed_transitions: 0,
            per,
            progress: 0,
            rng,
            cfg,
        })
    }

    pub fn config(&self) -> &BufferConfig {
        &self.cfg
    }
    pub fn dims(&self) -> Dims {
        self.dims
    }
    pub fn goal_space(&self) -> GoalSpace {
        self.goal_space
    }
    /// Rows of the ring.
    pub fn capacity(&self) -> usize {
        self.cap
    }

    /// Sampleable transitions: those of live completed episodes, plus the open episode's
    /// when it is sampleable (see [`ReplayBuffer::samples_open_episode`]).
    pub fn len(&self) -> usize {
        let open = if self.samples_open_episode() {
            self.open_steps()
        } else {
            0
        };
        self.completed_len() + open
    }

    /// Transitions of live completed episodes.
    fn completed_len(&self) -> usize {
        match (self.episodes.front(), self.episodes.back()) {
            (Some(first), Some(last)) => (last.before + last.len - first.before) as usize,
            _ => 0,
        }
    }

    /// Whether the episode being collected is sampled too: for a plain uniform buffer (no HER,
    /// no PER), as stable-baselines3's `ReplayBuffer`, so that off-policy learners train on the
    /// current episode once the step count passes `learning_starts`. HER needs the episode's
    /// end for its goals and PER gives priorities when an episode ends, so both sample
    /// completed episodes only.
    pub fn samples_open_episode(&self) -> bool {
        self.cfg.her.strategy == HerStrategy::None && self.per.is_none()
    }

    /// (start row, transitions, terminated) of live episode `e`; `e == episodes()` is the
    /// open episode.
    fn episode_view(&self, e: usize) -> (u64, u64, bool) {
        match self.episodes.get(e) {
            Some(ep) => (ep.start, ep.len, ep.terminated),
            None => {
                let o = self.open.as_ref().expect("a draw from the open episode");
                (o.start, o.len, o.terminated)
            }
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Live completed episodes.
    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }

    /// Transitions pushed into the episode not yet ended.
    pub fn open_steps(&self) -> usize {
        self.open.as_ref().map_or(0, |o| o.len as usize)
    }

    /// Rows ever written (each episode of L steps writes L + 1).
    pub fn rows_written(&self) -> u64 {
        self.written
    }

    /// Bytes held: ring arrays, priority trees and the episode table.
    pub fn bytes_allocated(&self) -> usize {
        let rows = self.cap * self.dims.row_bytes();
        let trees = self.per.as_ref().map_or(0, |p| p.tree.bytes());
        let episodes =
            self.episodes.capacity() * std::mem::size_of::<Episode>() + self.desired.capacity() * 4;
        rows + trees + episodes
    }

    /// Bytes held per sampleable transition (meaningful once the buffer is full).
    pub fn bytes_per_transition(&self) -> f64 {
        self.bytes_allocated() as f64 / self.len().max(1) as f64
    }

    /// Bytes per transition of a full buffer of `cfg` holding episodes of `episode_len` steps:
    /// rows (L + 1 per L transitions), the episode table, and the trees when PER is on.
    pub fn layout_bytes_per_transition(cfg: &BufferConfig, dims: Dims, episode_len: u64) -> f64 {
        let l = episode_len.max(1) as f64;
        let rows_per_transition = (l + 1.0) / l;
        let per_episode = (std::mem::size_of::<Episode>() + 4 * dims.goal) as f64;
        let transitions = cfg.capacity as f64 / rows_per_transition;
        let trees = if cfg.per.is_some() {
            PriorityTree::new(cfg.capacity).bytes() as f64
        } else {
            0.0
        };
        dims.row_bytes() as f64 * rows_per_transition + per_episode / l + trees / transitions
    }

    fn slot(&self, abs: u64) -> usize {
        (abs % self.cap as u64) as usize
    }

    fn obs_row(&self, abs: u64) -> &[f32] {
        let s = self.slot(abs) * self.dims.obs;
        &self.obs[s..s + self.dims.obs]
    }

    fn achieved_row(&self, abs: u64) -> &[f32] {
        let s = self.slot(abs) * self.dims.goal;
        &self.achieved[s..s + self.dims.goal]
    }

    fn action_row(&self, abs: u64) -> &[f32] {
        let s = self.slot(abs) * self.dims.action;
        &self.action[s..s + self.dims.action]
    }

    fn desired_of(&self, episode: usize) -> &[f32] {
        if episode == self.episodes.len() {
            return &self
                .open
                .as_ref()
                .expect("a draw from the open episode")
                .desired;
        }
        let g = self.dims.goal;
        let (a, b) = self.desired.as_slices();
        let s = episode * g;
        if s + g <= a.len() {
            &a[s..s + g]
        } else {
            &b[s - a.len()..s - a.len() + g]
        }
    }

    /// Writes state (obs, achieved) at the next row, dropping the episode it overwrites.
    fn write_state(&mut self, obs: &[f32], achieved: &[f32]) {
        let abs = self.written;
        while let Some(first) = self.episodes.front() {
            if first.start + self.cap as u64 > abs {
                break;
            }
            self.drop_oldest();
        }
        let s = self.slot(abs);
        self.obs[s * self.dims.obs..(s + 1) * self.dims.obs].copy_from_slice(obs);
        self.achieved[s * self.dims.goal..(s + 1) * self.dims.goal].copy_from_slice(achieved);
        self.written += 1;
    }

    fn drop_oldest(&mut self) {
        let Some(e) = self.episodes.pop_front() else {
            return;
        };
        self.desired.drain(..self.dims.goal);
        if let Some(per) = &mut self.per {
            for abs in e.start..e.start + e.len {
                per.tree.set((abs % self.cap as u64) as usize, 0.0);
            }
        }
    }

    /// Records one step of the current episode (the first push starts an episode). The
    /// transition is checked before anything is stored: sizes, finite values, the reward
    /// against `compute_reward(next achieved goal, desired goal)`, a goal fixed within the
    /// episode, and `obs` continuing the previous step's `next_obs`.
    pub fn push(&mut self, t: &Transition) -> Result<(), BufferError> {
        self.check_transition(t)?;
        let needed_rows = self.open.as_ref().map_or(2, |o| o.len + 2);
        if needed_rows > self.cap as u64 {
            return Err(BufferError::Push(format!(
                "episode of {} steps does not fit in capacity {} (an episode of L steps needs \
                 L + 1 rows): raise buffer.capacity",
                needed_rows - 1,
                self.cap
            )));
        }
        let start_state = self.open.is_none();
        if start_state {
            self.write_state(&t.obs.observation, &t.obs.achieved_goal);
            self.open = Some(OpenEpisode {
                start: self.written - 1,
                len: 0,
                desired: t.obs.desired_goal.clone(),
                terminated: false,
                truncated: false,
            });
        }
        let row = {
            let o = self.open.as_ref().expect("open episode");
            o.start + o.len
        };
        let a = self.slot(row) * self.dims.action;
        self.action[a..a + self.dims.action].copy_from_slice(t.action);
        self.write_state(&t.next_obs.observation, &t.next_obs.achieved_goal);
        let o = self.open.as_mut().expect("open episode");
        o.len += 1;
        o.terminated = t.terminated;
        o.truncated = t.truncated;
        Ok(())
    }

    fn check_transition(&self, t: &Transition) -> Result<(), BufferError> {
        let d = self.dims;
        let sizes = [
            ("obs.observation", t.obs.observation.len(), d.obs),
            ("obs.achieved_goal", t.obs.achieved_goal.len(), d.goal),
            ("obs.desired_goal", t.obs.desired_goal.len(), d.goal),
            ("action", t.action.len(), d.action),
            ("next_obs.observation", t.next_obs.observation.len(), d.obs),
            (
                "next_obs.achieved_goal",
                t.next_obs.achieved_goal.len(),
                d.goal,
            ),
            (
                "next_obs.desired_goal",
                t.next_obs.desired_goal.len(),
                d.goal,
            ),
        ];
        for (what, got, expected) in sizes {
            if got != expected {
                return Err(BufferError::Push(format!(
                    "{what} has {got} values, the buffer expects {expected}"
                )));
            }
        }
        let values: [(&str, &[f32]); 7] = [
            ("obs.observation", &t.obs.observation),
            ("obs.achieved_goal", &t.obs.achieved_goal),
            ("obs.desired_goal", &t.obs.desired_goal),
            ("action", t.action),
            ("next_obs.observation", &t.next_obs.observation),
            ("next_obs.achieved_goal", &t.next_obs.achieved_goal),
            ("next_obs.desired_goal", &t.next_obs.desired_goal),
        ];
        for (what, v) in values {
            if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(BufferError::Push(format!(
                    "{what}[{i}] is {x}: values must be finite"
                )));
            }
        }
        if t.terminated && t.truncated {
            return Err(BufferError::Push(
                "a step cannot be both terminated and truncated".into(),
            ));
        }
        if !same_bits(&t.obs.desired_goal, &t.next_obs.desired_goal) {
            return Err(BufferError::Push(
                "the desired goal changed within a transition; the buffer keeps one goal per \
                 episode"
                    .into(),
            ));
        }
        let expected = self
            .goal_space
            .compute_reward(&t.next_obs.achieved_goal, &t.next_obs.desired_goal);
        if t.reward != expected {
            return Err(BufferError::Push(format!(
                "reward {} differs from compute_reward(next achieved goal, desired goal) = \
                 {expected} (eps {}); the buffer derives rewards from its goal space, which \
                 must be the env's",
                t.reward, self.goal_space.eps
            )));
        }
        if let Some(o) = &self.open {
            if o.terminated || o.truncated {
                return Err(BufferError::Push(
                    "push after a terminated or truncated step: call end_episode first".into(),
                ));
            }
            let row = o.start + o.len;
            if !same_bits(&t.obs.observation, self.obs_row(row))
                || !same_bits(&t.obs.achieved_goal, self.achieved_row(row))
            {
                return Err(BufferError::Push(format!(
                    "obs of step {} is not the next_obs of step {}: push every step of an \
                     episode in order and call end_episode between episodes",
                    o.len,
                    o.len - 1
                )));
            }
            if !same_bits(&t.obs.desired_goal, &o.desired) {
                return Err(BufferError::Push(format!(
                    "the desired goal changed at step {} of the episode; the buffer keeps one \
                     goal per episode",
                    o.len
                )));
            }
        }
        Ok(())
    }

    /// Ends the current episode and makes its transitions sampleable (PER: at the largest
    /// priority seen so far). Without an open episode it does nothing.
    pub fn end_episode(&mut self) {
        let Some(o) = self.open.take() else {
            return;
        };
        let e = Episode {
            start: o.start,
            len: o.len,
            before: self.completed_transitions,
            terminated: o.terminated,
            truncated: o.truncated,
        };
        self.completed_transitions += o.len;
        self.desired.extend(o.desired);
        if let (Some(per), Some(pc)) = (&mut self.per, &self.cfg.per) {
            let leaf = per.max_priority.powf(pc.alpha);
            for abs in e.start..e.start + e.len {
                per.tree.set((abs % self.cap as u64) as usize, leaf);
            }
        }
        self.episodes.push_back(e);
    }
}

fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}
