//! `runner bench env`: the env's cost per step against the raw `mj_step` substeps it runs.
//!
//! For each task, one episode of uniform random actions (from the seed) is run through the env
//! and the controls it wrote (ctrl, qfrc_applied) are recorded. Then the same episode is replayed
//! in rounds, step by step in lockstep: (a) `Env::step` and (b) the raw substeps on a second
//! `Data` started from the same state, writing the recorded controls and calling `mj_step`. Both
//! run the same physics (the env's only addition is one `mj_kinematics` per action, which
//! renormalises quaternions in place; an untimed replay with it ends in the env's state bit for
//! bit), so the ratio of their times is the env's overhead. Resets (which include the pre-grasp of
//! open_drawer and pick_and_lift) are not timed: they are not agent steps.
//!
//! `--resets N` times resets instead: N resets per task over consecutive seeds, with the
//! placement retries they needed ([`Env::reset`] retries a failed placement with derived seeds).

use crate::env::{Env, EnvConfig, EnvError};
use crate::mujoco::Data;
use crate::rng;
use indicatif::{ProgressBar, ProgressStyle};
use rand::Rng as _;
use std::time::Instant;

/// One task's measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvBench {
    pub task: String,
    pub substeps: usize,
    pub env_steps_per_second: f64,
    pub raw_substeps_per_second: f64,
    /// Env time over the time of the same raw substeps, minus 1 (the two rates' ratio).
    pub overhead: f64,
    /// Median over steps of the same ratio (robust to preemption spikes).
    pub median_step_overhead: f64,
    pub rounds: usize,
    /// Whether every env replay, and an untimed raw replay with one `mj_kinematics` per action
    /// (what `Env::step` adds to the physics), ended in the same state, bit for bit.
    pub same_trajectory: bool,
}

/// The overhead the env may add over its physics substeps.
pub const MAX_OVERHEAD: f64 = 0.05;

/// Measures one task for about `seconds` (at least 3 rounds of `steps` env steps).
pub fn bench_task(task: &str, seconds: f64, steps: usize, seed: u64) -> Result<EnvBench, EnvError> {
    let mut env = Env::new(&EnvConfig::new(task))?;
    let mut action_rng = rng::stream(seed, "bench_env_actions", 0);
    let actions: Vec<Vec<f32>> = (0..steps)
        .map(|_| {
            (0..env.action_dim())
                .map(|_| action_rng.gen_range(-1.0f32..=1.0))
                .collect()
        })
        .collect();

    // Record the inputs the env writes, once.
    env.reset(seed)?;
    let start = env.sim_state();
    let mut inputs = Vec::with_capacity(steps);
    for a in &actions {
        env.step(a)?;
        let d = env.data();
        inputs.push((d.ctrl().to_vec(), d.qfrc_applied().to_vec()));
    }
    let env_digest = env.state_digest();
    let substeps = env.info().substeps;
    let mut raw = Data::new(env.model());

    // Env and raw steps alternate, so both see the same machine load; each pair of steps runs
    // the same physics, and the median of the paired ratios is robust to preemption spikes.
    let mut ratios = Vec::new();
    let (mut env_time, mut raw_time) = (0.0, 0.0);
    let mut same_trajectory = true;
    let mut rounds = 0;
    let began = Instant::now();
    while rounds < 3 || began.elapsed().as_secs_f64() < seconds {
        env.reset(seed)?;
        raw.set_state(&start)?;
        for (a, (ctrl, qfrc)) in actions.iter().zip(&inputs) {
            let t = Instant::now();
            env.step(a)?;
            let e = t.elapsed().as_secs_f64();
            let t = Instant::now();
            raw.ctrl_mut().copy_from_slice(ctrl);
            raw.qfrc_applied_mut().copy_from_slice(qfrc);
            for _ in 0..substeps {
                raw.step()?;
            }
            let r = t.elapsed().as_secs_f64();
            env_time += e;
            raw_time += r;
            ratios.push(e / r);
        }
        same_trajectory &= env.state_digest() == env_digest;
        rounds += 1;
    }
    // Untimed check that the env adds nothing to the physics but its one mj_kinematics per
    // action (which renormalises quaternions in place, so it shows in the last bits).
    raw.set_state(&start)?;
    for (ctrl, qfrc) in &inputs {
        raw.ctrl_mut().copy_from_slice(ctrl);
        raw.qfrc_applied_mut().copy_from_slice(qfrc);
        for _ in 0..substeps {
            raw.step()?;
        }
        raw.kinematics()?;
    }
    same_trajectory &= raw.state_digest() == env_digest;
    ratios.sort_by(f64::total_cmp);
    Ok(EnvBench {
        task: task.to_string(),
        substeps,
        env_steps_per_second: (rounds * steps) as f64 / env_time,
        raw_substeps_per_second: (rounds * steps * substeps) as f64 / raw_time,
        overhead: env_time / raw_time - 1.0,
        median_step_overhead: ratios[ratios.len() / 2] - 1.0,
        rounds,
        same_trajectory,
    })
}

/// Runs [`bench_task`] for each task and prints a table; returns the rows.
pub fn run(tasks: &[String], seconds: f64, seed: u64) -> Result<Vec<EnvBench>, EnvError> {
    println!(
        "{:<18} {:>12} {:>16} {:>9} {:>10} {:>12} {:>7}  same trajectory",
        "task", "env steps/s", "raw substeps/s", "substeps", "overhead", "median/step", "rounds"
    );
    let mut rows = Vec::new();
    for task in tasks {
        let b = bench_task(task, seconds, 200, seed)?;
        println!(
            "{:<18} {:>12.1} {:>16.0} {:>9} {:>9.2}% {:>11.2}% {:>7}  {}  {}",
            b.task,
            b.env_steps_per_second,
            b.raw_substeps_per_second,
            b.substeps,
            100.0 * b.overhead,
            100.0 * b.median_step_overhead,
            b.rounds,
            if b.same_trajectory { "yes" } else { "NO" },
            if b.overhead <= MAX_OVERHEAD {
                "ok (<= 5%)"
            } else {
                "OVER 5%"
            }
        );
        rows.push(b);
    }
    if let Some(b) = rows.iter().find(|b| !b.same_trajectory) {
        return Err(EnvError::Invalid(format!(
            "bench env: {}: the env's trajectory differs from its own physics substeps",
            b.task
        )));
    }
    Ok(rows)
}

/// Resets of one task over consecutive seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct ResetBench {
    pub task: String,
    pub resets: u64,
    pub resets_per_second: f64,
    /// Retries of all resets together.
    pub retries: u64,
    /// Seeds that needed at least one retry.
    pub seeds_retried: u64,
    /// The most retries one reset needed, and its seed.
    pub max_retries: (u32, u64),
}

/// `n` resets of `task` with the seeds `first_seed..first_seed + n`; the first error ends it.
/// `bar` (if any) advances once per reset.
pub fn bench_resets(
    task: &str,
    n: u64,
    first_seed: u64,
    bar: Option<&ProgressBar>,
) -> Result<ResetBench, EnvError> {
    let mut env = Env::new(&EnvConfig::new(task))?;
    let (mut seeds_retried, mut max_retries) = (0, (0, first_seed));
    let began = Instant::now();
    for seed in first_seed..first_seed + n {
        env.reset(seed)?;
        let r = env.last_reset_retries();
        if r > 0 {
            seeds_retried += 1;
        }
        if r > max_retries.0 {
            max_retries = (r, seed);
        }
        if let Some(bar) = bar {
            bar.inc(1);
        }
    }
    let seconds = began.elapsed().as_secs_f64();
    Ok(ResetBench {
        task: task.to_string(),
        resets: n,
        resets_per_second: n as f64 / seconds,
        retries: env.total_reset_retries(),
        seeds_retried,
        max_retries,
    })
}

/// Runs [`bench_resets`] for each task with a progress bar per task and prints a table.
pub fn run_resets(tasks: &[String], n: u64, first_seed: u64) -> Result<Vec<ResetBench>, EnvError> {
    println!(
        "{:<18} {:>8} {:>10} {:>8} {:>13} {:>12}  seeds",
        "task", "resets", "resets/s", "retries", "seeds retried", "max retries"
    );
    let mut rows = Vec::new();
    for task in tasks {
        let bar = ProgressBar::new(n).with_style(
            ProgressStyle::with_template("{msg:<18} {bar:40} {pos}/{len} resets, ETA {eta}")
                .expect("valid template"),
        );
        bar.set_message(task.clone());
        let b = bench_resets(task, n, first_seed, Some(&bar));
        bar.finish_and_clear();
        let b = b?;
        println!(
            "{:<18} {:>8} {:>10.1} {:>8} {:>13} {:>12}  {}..{} (max at {})",
            b.task,
            b.resets,
            b.resets_per_second,
            b.retries,
            b.seeds_retried,
            b.max_retries.0,
            first_seed,
            first_seed + n - 1,
            b.max_retries.1
        );
        rows.push(b);
    }
    Ok(rows)
}
