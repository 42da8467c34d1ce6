//! Resets never end a run: a failed placement is retried with seeds derived from the episode
//! seed (same seed, same retries, same bytes), a bounded number of times, then the error names
//! the task and the seed; 10,000 consecutive seeds of every study task reset without an error.

use panda_rl::env::{
    reset_attempt_seed, tasks, Env, EnvConfig, EnvError, GoalObs, GoalSpace, Task, TaskInfo,
    RESET_ATTEMPTS,
};
use panda_rl::mujoco::{Data, Model};
use panda_rl::rng::Rng;
use rand::Rng as _;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;

/// A real task whose placement fails with probability `fail` (a draw from the reset's own
/// generator, before the task's), or always with another error when `fatal`.
struct Flaky {
    inner: Box<dyn Task>,
    fail: f64,
    fatal: bool,
    calls: Arc<AtomicU32>,
}

impl Task for Flaky {
    fn info(&self) -> TaskInfo {
        self.inner.info()
    }
    fn model(&self) -> &Model {
        self.inner.model()
    }
    fn goal_space(&self) -> GoalSpace {
        self.inner.goal_space()
    }
    fn reset(&mut self, data: &mut Data, rng: &mut Rng) -> Result<(), EnvError> {
        self.calls.fetch_add(1, Ordering::SeqCst);
        if self.fatal {
            return Err(EnvError::Invalid("broken scene".into()));
        }
        if rng.gen_bool(self.fail) {
            return Err(EnvError::Placement("the block slipped".into()));
        }
        self.inner.reset(data, rng)
    }
    fn apply_action(&mut self, data: &mut Data, action: &[f64]) -> Result<(), EnvError> {
        self.inner.apply_action(data, action)
    }
    fn observe(&self, data: &Data) -> GoalObs {
        self.inner.observe(data)
    }
    fn set_goal(&mut self, data: &mut Data, goal: &[f32]) -> Result<(), EnvError> {
        self.inner.set_goal(data, goal)
    }
}

fn flaky(task: &str, fail: f64, fatal: bool) -> (Env, Arc<AtomicU32>) {
    let cfg = EnvConfig::new(task);
    let calls = Arc::new(AtomicU32::new(0));
    let t = Flaky {
        inner: tasks::make(task, &cfg).unwrap(),
        fail,
        fatal,
        calls: calls.clone(),
    };
    (Env::from_task(Box::new(t), &cfg).unwrap(), calls)
}

/// The retry path of a real task: retried resets succeed, and the same seed gives the same
/// retries and the same initial state, bit for bit.
#[test]
fn failed_placements_are_retried_deterministically() {
    let (mut a, calls) = flaky("pick_and_lift", 0.5, false);
    let (mut b, _) = flaky("pick_and_lift", 0.5, false);
    let mut retried = 0;
    let mut total = 0;
    for seed in 0..30 {
        let before = calls.load(Ordering::SeqCst);
        let oa = a.reset(seed).unwrap();
        let r = a.last_reset_retries();
        assert_eq!(calls.load(Ordering::SeqCst) - before, r + 1, "seed {seed}");
        assert_eq!(oa, b.reset(seed).unwrap(), "seed {seed}");
        assert_eq!(a.state_digest(), b.state_digest(), "seed {seed}");
        assert_eq!(r, b.last_reset_retries(), "seed {seed}");
        // The accepted attempt's generator is the derived seed's: its first draw passed.
        let mut check = <Rng as rand::SeedableRng>::seed_from_u64(reset_attempt_seed(seed, r));
        assert!(!check.gen_bool(0.5), "seed {seed}");
        retried += u32::from(r > 0);
        total += u64::from(r);
    }
    assert_eq!(a.total_reset_retries(), total);
    // With p = 0.5 per attempt, about half of 30 seeds need a retry.
    assert!((8..=22).contains(&retried), "{retried} of 30 seeds retried");
    // Attempt seeds are the seed itself, then distinct derived seeds.
    assert_eq!(reset_attempt_seed(7, 0), 7);
    let derived: std::collections::BTreeSet<u64> = (0..RESET_ATTEMPTS)
        .map(|k| reset_attempt_seed(7, k))
        .collect();
    assert_eq!(derived.len(), RESET_ATTEMPTS as usize);
}

#[test]
fn retries_are_bounded_and_the_error_names_task_and_seed() {
    let (mut env, calls) = flaky("reach_target", 1.0, false);
    let err = env.reset(1234).unwrap_err();
    assert_eq!(calls.load(Ordering::SeqCst), RESET_ATTEMPTS);
    assert!(
        matches!(err, EnvError::ResetFailed { seed: 1234, .. }),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("reach_target") && msg.contains("seed 1234") && msg.contains("slipped"),
        "{msg}"
    );
    // A failed reset leaves the env unusable until a reset succeeds.
    assert!(matches!(env.step(&[0.0; 8]), Err(EnvError::NotReset)));
    // Other errors are not placement failures: no retry.
    let (mut env, calls) = flaky("reach_target", 0.0, true);
    assert!(matches!(env.reset(5), Err(EnvError::Invalid(_))));
    assert_eq!(calls.load(Ordering::SeqCst), 1);
}

/// 10,000 consecutive seeds reset without an error (retries allowed, reported).
fn ten_thousand_seeds(task: &str) {
    let b = panda_rl::bench::env::bench_resets(task, 10_000, 0, None)
        .unwrap_or_else(|e| panic!("{task}: {e}"));
    assert_eq!(b.resets, 10_000);
    assert!(b.max_retries.0 < RESET_ATTEMPTS, "{task}: {b:?}");
    eprintln!("{task}: {b:?}");
}

#[test]
fn ten_thousand_seeds_reach_target() {
    ten_thousand_seeds("reach_target");
}

#[test]
fn ten_thousand_seeds_push_button() {
    ten_thousand_seeds("push_button");
}

#[test]
fn ten_thousand_seeds_toilet_seat_down() {
    ten_thousand_seeds("toilet_seat_down");
}

#[test]
fn ten_thousand_seeds_open_drawer() {
    ten_thousand_seeds("open_drawer");
}

#[test]
fn ten_thousand_seeds_pick_and_lift() {
    ten_thousand_seeds("pick_and_lift");
}
