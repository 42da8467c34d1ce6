//! Helpers of the baseline tests that train through `runner train` (TD3, SAC, PPO).
#![allow(dead_code)]

use crate::common::*;
use panda_rl::agent::RunLength;
use panda_rl::buffer::Batch;
use panda_rl::rng::stream;
use panda_rl::store::csv::read_csv;
use rand::Rng as _;
use std::path::Path;

/// A point_reach run spec with 50-step episodes.
pub fn spec(
    algorithm: &str,
    seed: u64,
    episodes: u64,
    eval_every: u64,
    checkpoint_every: u64,
    hyper: &str,
) -> String {
    format!(
        "task: point_reach\nalgorithm: {algorithm}\nseed: {seed}\nepisodes: {episodes}\n\
         max_steps: 50\neval: {{every: {eval_every}, episodes: 10}}\n\
         checkpoint_every: {checkpoint_every}\nsave_episodes: {{train_every: 25}}\n\
         hyperparameters: {hyper}\n"
    )
}

/// Greedy success rate of every evaluation.
pub fn eval_success(dir: &Path) -> Vec<f64> {
    let (_, rows) = read_csv(&dir.join("eval.csv")).unwrap();
    rows.iter().map(|r| r[2].parse().unwrap()).collect()
}

/// Trains seeds 0, 1, 2 and asserts that each one's last three evaluations average at least
/// 90% greedy success, and that the first evaluation did not.
pub fn assert_solves_point_reach(algorithm: &str, episodes: u64, eval_every: u64, hyper: &str) {
    for seed in 0..3 {
        let d = scratch(&format!("{algorithm}_point_reach_{seed}"));
        write(
            &d.join("run.yaml"),
            &spec(algorithm, seed, episodes, eval_every, episodes, hyper),
        );
        train(&d);
        let s = eval_success(&d);
        let last = s[s.len() - 3..].iter().sum::<f64>() / 3.0;
        assert!(
            last >= 0.9,
            "{algorithm} seed {seed}: greedy success of the last 3 evaluations {last} ({s:?})"
        );
        assert!(
            s[0] < 0.9,
            "{algorithm} seed {seed}: solved before learning ({s:?})"
        );
    }
}

/// Trains `text` twice in fresh folders and asserts identical logs and saved episodes, and
/// that losses were logged.
pub fn assert_same_seed_same_run(name: &str, text: &str) {
    let a = scratch(&format!("{name}_a"));
    let b = scratch(&format!("{name}_b"));
    write(&a.join("run.yaml"), text);
    write(&b.join("run.yaml"), text);
    train(&a);
    train(&b);
    for f in ["train.csv", "eval.csv"] {
        assert_eq!(
            csv_without_wall_clock(&a.join(f)),
            csv_without_wall_clock(&b.join(f)),
            "{name}: {f} differs between same-seed runs"
        );
    }
    assert_eq!(
        std::fs::read(a.join("episodes.bin")).unwrap(),
        std::fs::read(b.join("episodes.bin")).unwrap(),
        "{name}: saved episodes differ between same-seed runs"
    );
    let (_, rows) = read_csv(&a.join("train.csv")).unwrap();
    assert!(
        rows.iter().any(|r| !r[6].is_empty()),
        "{name}: no losses were logged"
    );
}

/// The run length hyperparameters are checked against: `episodes` of 100 steps.
pub fn run(episodes: u64) -> RunLength {
    RunLength {
        episodes,
        max_steps: 100,
    }
}

/// A batch of `n` uniform transitions of dims (obs, goal, action) from the stream `name`:
/// every third rewarded, every fifth done, unit weights.
pub fn uniform_batch(name: &str, seed: u64, n: usize, (o, g, a): (usize, usize, usize)) -> Batch {
    let mut rng = stream(seed, name, 0);
    let mut v = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.gen_range(-1.0f32..1.0)).collect() };
    let obs = v(n * o);
    let next_obs = v(n * o);
    let goal = v(n * g);
    let action = v(n * a);
    Batch {
        size: n,
        obs_dim: o,
        goal_dim: g,
        action_dim: a,
        obs,
        action,
        reward: (0..n).map(|i| (i % 3 == 0) as u8 as f32).collect(),
        next_obs,
        desired_goal: goal,
        done: (0..n).map(|i| (i % 5 == 0) as u8 as f32).collect(),
        weights: vec![1.0; n],
        indices: (0..n).collect(),
        relabelled: vec![false; n],
    }
}
