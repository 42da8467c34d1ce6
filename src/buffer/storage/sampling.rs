//! Sampling from the replay buffer: uniform or stratified by priority (PER, with its importance
//! weights and priority updates), HER goal choice per draw and n-step returns.

use super::super::config::{HerStrategy, RelabelMix, RelabelledDone};
use super::super::{Batch, BufferError};
use super::ReplayBuffer;
use crate::rng::Rng;
use rand::Rng as _;

/// Which goal a sampled transition is trained on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GoalChoice {
    Real,
    /// The next achieved goal of transition j of the same episode.
    Relabel(u64),
}

impl ReplayBuffer {
    /// Sets the progress counter of the beta schedule (episodes, or whatever unit
    /// `per.beta_horizon` is in).
    pub fn set_progress(&mut self, progress: u64) {
        self.progress = progress;
    }

    pub fn progress(&self) -> u64 {
        self.progress
    }

    /// Beta at the current progress (`None` without PER).
    pub fn beta(&self) -> Option<f64> {
        self.cfg.per.as_ref().map(|p| p.beta(self.progress))
    }

    /// `n` transitions (with replacement), beta from the schedule.
    pub fn sample(&mut self, n: usize) -> Result<Batch, BufferError> {
        let mut b = Batch::default();
        self.sample_into(n, None, &mut b)?;
        Ok(b)
    }

    /// `n` transitions with an explicit beta in [0, 1] (ignored without PER).
    pub fn sample_with_beta(&mut self, n: usize, beta: f64) -> Result<Batch, BufferError> {
        let mut b = Batch::default();
        self.sample_into(n, Some(beta), &mut b)?;
        Ok(b)
    }

    /// Fills `batch` (reusing its allocations) with `n` transitions; `beta` overrides the
    /// schedule. PER samples stratified: one draw in each of `n` equal slices of the total
    /// priority mass. HER then relabels each draw independently.
    pub fn sample_into(
        &mut self,
        n: usize,
        beta: Option<f64>,
        batch: &mut Batch,
    ) -> Result<(), BufferError> {
        self.sample_returns_into(n, beta, 1, 1.0, batch, None)
    }

    /// As [`ReplayBuffer::sample_into`] with `n_step`-step returns: for a transition at step t
    /// (goal chosen as usual, real or relabelled), `reward` is sum_{k<m} gamma^k r_{t+k}, every
    /// r recomputed for the chosen goal, `next_obs` is s_{t+m} and `discount[i]` is gamma^m,
    /// where m <= n_step stops at the first step that ends the episode for that goal (real goal:
    /// the episode's terminating last step; relabelled goal: the first step that reaches it,
    /// where HER's `done` is, or with `her.relabelled_done: env` the real goal's rule), and at
    /// the last stored step (time limit or the open episode: bootstrapped, not done). A
    /// relabelled goal j >= t is reached at step j at the latest, so by default the window never
    /// looks past it. No extra random draws: the same seed samples the same rows and goals as
    /// `sample_into`, and n_step 1 gives its batch.
    pub fn sample_n_step_into(
        &mut self,
        n: usize,
        beta: Option<f64>,
        n_step: usize,
        gamma: f64,
        batch: &mut Batch,
        discount: &mut Vec<f32>,
    ) -> Result<(), BufferError> {
        if n_step == 0 {
            return Err(BufferError::Sample("n_step must be at least 1".into()));
        }
        discount.clear();
        self.sample_returns_into(n, beta, n_step, gamma, batch, Some(discount))
    }

    fn sample_returns_into(
        &mut self,
        n: usize,
        beta: Option<f64>,
        n_step: usize,
        gamma: f64,
        batch: &mut Batch,
        mut discount: Option<&mut Vec<f32>>,
    ) -> Result<(), BufferError> {
        let len = self.check_sample(n, beta)?;
        self.reset_batch(batch, n);
        let keep_env_done = self.cfg.her.relabelled_done == RelabelledDone::Env;
        let (draws, choices) = self.draw_rows_and_goals(n, len, beta);
        for (&(episode, abs, weight), &choice) in draws.iter().zip(&choices) {
            let (start, len, terminated) = self.episode_view(episode);
            let step = abs - start;
            let goal = match choice {
                GoalChoice::Real => self.desired_of(episode),
                GoalChoice::Relabel(j) => self.achieved_row(start + j + 1),
            };
            // Rewards of steps t, t+1, .. for this goal until one ends the episode for it.
            let horizon = (n_step as u64).min(len - step);
            let (mut ret, mut scale, mut k, mut done) = (0.0f64, 1.0f64, 0u64, false);
            while k < horizon && !done {
                let reached = self
                    .goal_space
                    .is_success(self.achieved_row(abs + k + 1), goal);
                let r = self.goal_space.reward.value(reached);
                ret += scale * f64::from(r);
                scale *= gamma;
                k += 1;
                done = match (choice, keep_env_done) {
                    (GoalChoice::Real, _) | (GoalChoice::Relabel(_), true) => {
                        terminated && step + k == len
                    }
                    (GoalChoice::Relabel(_), false) => reached,
                };
            }
            if let Some(d) = discount.as_deref_mut() {
                d.push(scale as f32);
            }
            batch.obs.extend_from_slice(self.obs_row(abs));
            batch.action.extend_from_slice(self.action_row(abs));
            batch.next_obs.extend_from_slice(self.obs_row(abs + k));
            batch.desired_goal.extend_from_slice(goal);
            batch.reward.push(ret as f32);
            batch.done.push(if done { 1.0 } else { 0.0 });
            batch.weights.push(weight);
            batch.indices.push(self.slot(abs));
            batch.relabelled.push(choice != GoalChoice::Real);
        }
        Ok(())
    }

    /// The number of transitions to sample from, or why a batch of `n` cannot be drawn.
    fn check_sample(&self, n: usize, beta: Option<f64>) -> Result<usize, BufferError> {
        if n == 0 {
            return Err(BufferError::Sample("batch size must be at least 1".into()));
        }
        let len = self.len();
        if len == 0 {
            return Err(BufferError::Sample(if self.samples_open_episode() {
                "the buffer holds no transition yet".into()
            } else {
                "the buffer holds no completed episode yet".into()
            }));
        }
        if let Some(b) = beta {
            if !(0.0..=1.0).contains(&b) {
                return Err(BufferError::Sample(format!(
                    "beta must be in [0, 1], got {b}"
                )));
            }
        }
        Ok(len)
    }

    /// Empties `batch` (keeping its allocations) for `n` rows of this buffer's sizes.
    fn reset_batch(&self, batch: &mut Batch, n: usize) {
        let d = self.dims;
        batch.size = n;
        batch.obs_dim = d.obs;
        batch.goal_dim = d.goal;
        batch.action_dim = d.action;
        for v in [
            &mut batch.obs,
            &mut batch.action,
            &mut batch.reward,
            &mut batch.next_obs,
            &mut batch.desired_goal,
            &mut batch.done,
            &mut batch.weights,
        ] {
            v.clear();
        }
        batch.indices.clear();
        batch.relabelled.clear();
        batch.obs.reserve(n * d.obs);
        batch.next_obs.reserve(n * d.obs);
        batch.action.reserve(n * d.action);
        batch.desired_goal.reserve(n * d.goal);
    }

    /// Every row of a batch first, then every row's goal: (episode, absolute row, IS weight)
    /// and the goal choice. The row reads that follow are independent of each other and
    /// overlap in memory.
    fn draw_rows_and_goals(
        &mut self,
        n: usize,
        len: usize,
        beta: Option<f64>,
    ) -> (Vec<(usize, u64, f32)>, Vec<GoalChoice>) {
        let mix = self.cfg.her.mix();
        let strategy = self.cfg.her.strategy;
        let is = self.is_weight_params(len, beta);
        let mut draws: Vec<(usize, u64, f32)> = Vec::with_capacity(n);
        if self.per.is_some() {
            self.prioritized_draws(n, is, &mut draws);
        } else {
            for _ in 0..n {
                let (e, abs) = self.uniform_draw(len);
                draws.push((e, abs, 1.0));
            }
        }
        let choices: Vec<GoalChoice> = draws
            .iter()
            .map(|&(episode, abs, _)| {
                let (start, len, _) = self.episode_view(episode);
                let step = abs - start;
                debug_assert!(step < len, "sampled a row that is not a transition");
                choose_goal(&mut self.rng, strategy, &mix, step, len)
            })
            .collect();
        (draws, choices)
    }

    /// (N, beta, max weight) when PER applies IS weights.
    fn is_weight_params(&self, len: usize, beta: Option<f64>) -> Option<(f64, f64, f64)> {
        let (per, pc) = (self.per.as_ref()?, self.cfg.per.as_ref()?);
        if !pc.apply_is_weights {
            return None;
        }
        let b = beta.unwrap_or_else(|| pc.beta(self.progress));
        let count = len as f64;
        let max_w = (count * (per.tree.min() / per.tree.total())).powf(-b);
        Some((count, b, max_w))
    }

    /// `n` draws stratified by priority mass, one uniform in each of `n` equal slices:
    /// (episode index, absolute row, IS weight).
    fn prioritized_draws(
        &mut self,
        n: usize,
        is: Option<(f64, f64, f64)>,
        out: &mut Vec<(usize, u64, f32)>,
    ) {
        let total = self.per.as_ref().expect("per state").tree.total();
        let masses: Vec<f64> = (0..n)
            .map(|i| total / n as f64 * (i as f64 + self.rng.gen::<f64>()))
            .collect();
        let tree = &self.per.as_ref().expect("per state").tree;
        let mut slots = Vec::with_capacity(n);
        let found = tree.find_many(&masses, &mut slots);
        assert!(found, "a non-empty buffer has active leaves");
        for slot in slots {
            let leaf = tree.get(slot);
            let abs = self.abs_of_slot(slot);
            let w = match is {
                Some((count, beta, max_w)) => ((count * (leaf / total)).powf(-beta) / max_w) as f32,
                None => 1.0,
            };
            out.push((self.episode_of_row(abs), abs, w));
        }
    }

    /// A uniformly drawn live transition: (episode index, absolute row); the index
    /// `episodes()` is the open episode (when it is sampleable).
    fn uniform_draw(&mut self, len: usize) -> (usize, u64) {
        let j = self.rng.gen_range(0..len as u64);
        let completed = self.completed_len() as u64;
        if j >= completed {
            let o = self
                .open
                .as_ref()
                .expect("draws beyond completed episodes are open ones");
            return (self.episodes.len(), o.start + (j - completed));
        }
        let target = self.episodes[0].before + j;
        let e = self.episodes.partition_point(|ep| ep.before <= target) - 1;
        let ep = &self.episodes[e];
        (e, ep.start + (target - ep.before))
    }

    /// The absolute row now stored in ring slot `slot`.
    fn abs_of_slot(&self, slot: usize) -> u64 {
        let cap = self.cap as u64;
        let last = self.written - 1;
        last - ((last % cap + cap - slot as u64) % cap)
    }

    /// Index of the live episode containing absolute row `abs`.
    fn episode_of_row(&self, abs: u64) -> usize {
        self.episodes.partition_point(|ep| ep.start <= abs) - 1
    }

    /// PER: sets p = |td| + eps for the transitions in ring slots `indices` (from
    /// `Batch.indices`). Slots that hold no sampleable transition any more are skipped; returns
    /// how many were updated. Nothing changes when any input is invalid.
    pub fn update_priorities(
        &mut self,
        indices: &[usize],
        td_errors: &[f32],
    ) -> Result<usize, BufferError> {
        let (Some(per), Some(pc)) = (&mut self.per, &self.cfg.per) else {
            return Err(BufferError::Priority(
                "the buffer samples uniformly (no buffer.per section)".into(),
            ));
        };
        if indices.len() != td_errors.len() {
            return Err(BufferError::Priority(format!(
                "{} indices but {} td errors",
                indices.len(),
                td_errors.len()
            )));
        }
        if let Some((i, &s)) = indices.iter().enumerate().find(|(_, &s)| s >= self.cap) {
            return Err(BufferError::Priority(format!(
                "indices[{i}] = {s} is outside the buffer (capacity {})",
                self.cap
            )));
        }
        if let Some((i, x)) = td_errors.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(BufferError::Priority(format!(
                "td_errors[{i}] is {x}: td errors must be finite"
            )));
        }
        let mut updated = 0;
        for (&slot, &td) in indices.iter().zip(td_errors) {
            if per.tree.get(slot) <= 0.0 {
                continue;
            }
            let p = f64::from(td).abs() + pc.eps;
            per.max_priority = per.max_priority.max(p);
            per.tree.set(slot, p.powf(pc.alpha));
            updated += 1;
        }
        Ok(updated)
    }

    /// PER: the priority leaf p^alpha of a ring slot (0 when not sampleable).
    pub fn priority_leaf(&self, slot: usize) -> Option<f64> {
        self.per.as_ref().map(|p| p.tree.get(slot))
    }

    /// PER: the sum and the minimum over sampleable leaves.
    pub fn priority_total_and_min(&self) -> Option<(f64, f64)> {
        self.per.as_ref().map(|p| (p.tree.total(), p.tree.min()))
    }

    /// PER: the largest priority seen so far.
    pub fn max_priority(&self) -> Option<f64> {
        self.per.as_ref().map(|p| p.max_priority)
    }
}

/// The goal of a sampled transition at `step` of an episode of `len` steps.
fn choose_goal(
    rng: &mut Rng,
    strategy: HerStrategy,
    mix: &RelabelMix,
    step: u64,
    len: u64,
) -> GoalChoice {
    if strategy == HerStrategy::None {
        return GoalChoice::Real;
    }
    let u: f64 = rng.gen();
    if u < mix.real {
        return GoalChoice::Real;
    }
    match strategy {
        HerStrategy::None => GoalChoice::Real,
        HerStrategy::Final => GoalChoice::Relabel(len - 1),
        HerStrategy::Future => GoalChoice::Relabel(rng.gen_range(step..len)),
        HerStrategy::Episode => GoalChoice::Relabel(rng.gen_range(0..len)),
        HerStrategy::FinalFuture if u < mix.real + mix.final_goal => GoalChoice::Relabel(len - 1),
        HerStrategy::FinalFuture => GoalChoice::Relabel(rng.gen_range(step..len)),
    }
}
