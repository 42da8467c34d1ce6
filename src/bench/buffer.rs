//! `runner bench buffer`: bytes per transition for every task's layout, and the time to sample
//! a batch from a full buffer (uniform, PER, PER + HER), as ratios measured in one run.

use super::time_it;
use crate::buffer::Transition;
use crate::buffer::{Batch, BufferConfig, Dims, HerConfig, HerStrategy, PerConfig, ReplayBuffer};
use crate::env::{tasks, GoalObs, GoalSpace};
use crate::rng;
use anyhow::{bail, Context};
use rand::Rng as _;
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone)]
pub struct BufferBench {
    /// The task whose layout the sampling runs use (default: the first task).
    pub task: Option<String>,
    pub capacity: usize,
    pub batch: usize,
    /// Steps per synthetic episode.
    pub episode_steps: u64,
    /// Minimum seconds per timing.
    pub seconds: f64,
}

impl Default for BufferBench {
    fn default() -> Self {
        BufferBench {
            task: None,
            capacity: 500_000,
            batch: 256,
            episode_steps: 200,
            seconds: 2.0,
        }
    }
}

fn variants(capacity: usize) -> [(&'static str, BufferConfig); 3] {
    let per = Some(PerConfig::default());
    let future = HerConfig {
        strategy: HerStrategy::Future,
        k: 4,
        ..HerConfig::default()
    };
    [
        (
            "uniform",
            BufferConfig {
                capacity,
                ..BufferConfig::default()
            },
        ),
        (
            "PER",
            BufferConfig {
                capacity,
                per: per.clone(),
                ..BufferConfig::default()
            },
        ),
        (
            "PER+HER future k=4",
            BufferConfig {
                capacity,
                per,
                her: future,
            },
        ),
    ]
}

pub fn run(opts: &BufferBench) -> anyhow::Result<()> {
    if opts.batch == 0 {
        bail!("--batch must be at least 1");
    }
    if !(opts.seconds.is_finite() && opts.seconds > 0.0) {
        bail!("--seconds must be a positive number, got {}", opts.seconds);
    }
    if opts.episode_steps == 0 || opts.episode_steps + 1 > opts.capacity as u64 {
        bail!(
            "--episode-steps must be in [1, capacity - 1] = [1, {}], got {}",
            opts.capacity.saturating_sub(1),
            opts.episode_steps
        );
    }
    let probe = variants(opts.capacity);
    probe[0].1.validate()?;

    println!(
        "bytes per transition, full buffer of {} rows, {}-step episodes (uniform | with PER trees)",
        opts.capacity, opts.episode_steps
    );
    println!(
        "  {:<20} {:>4} {:>4} {:>4} {:>9} {:>9} {:>9} {:>10}",
        "task", "obs", "goal", "act", "row B", "uniform", "PER", "PER MB"
    );
    for name in tasks::NAMES {
        let info = tasks::info(name)?;
        let dims = Dims::of(&info);
        let uniform =
            ReplayBuffer::layout_bytes_per_transition(&probe[0].1, dims, opts.episode_steps);
        let per = ReplayBuffer::layout_bytes_per_transition(&probe[1].1, dims, opts.episode_steps);
        let transitions =
            opts.capacity as f64 * opts.episode_steps as f64 / (opts.episode_steps + 1) as f64;
        println!(
            "  {:<20} {:>4} {:>4} {:>4} {:>9} {:>9.1} {:>9.1} {:>10.1}",
            name,
            dims.obs,
            dims.goal,
            dims.action,
            dims.row_bytes(),
            uniform,
            per,
            per * transitions / 1e6
        );
    }

    let task = opts
        .task
        .clone()
        .unwrap_or_else(|| tasks::NAMES[0].to_string());
    let info = tasks::info(&task).with_context(|| format!("--task {task}"))?;
    let dims = Dims::of(&info);
    let goal = GoalSpace::new(dims.goal, info.eps);
    println!(
        "\nsampling {} transitions from a full buffer, layout of {task} (obs {}, goal {}, action {})",
        opts.batch, dims.obs, dims.goal, dims.action
    );
    let mut base = None;
    for (label, cfg) in variants(opts.capacity) {
        let mut buf = ReplayBuffer::new(cfg, dims, goal, rng::stream(0, "bench-buffer", 0))?;
        let t0 = Instant::now();
        let pushes = fill(&mut buf, opts.episode_steps)?;
        let push_us = t0.elapsed().as_secs_f64() * 1e6 / pushes as f64;
        if buf.config().per.is_some() {
            spread_priorities(&mut buf)?;
        }
        let mut batch = Batch::default();
        let (n, secs) = time_it(opts.seconds, 20, || {
            buf.sample_into(opts.batch, None, &mut batch)
                .expect("sampling a full buffer");
        });
        let us = secs * 1e6 / n as f64;
        let ratio = *base.get_or_insert(us);
        let mut line = format!(
            "  {label:<20} {us:>9.1} us/batch  ({:.2}x uniform)  {:.1} B/transition  {} transitions  push {push_us:.2} us",
            us / ratio,
            buf.bytes_per_transition(),
            buf.len()
        );
        if buf.config().per.is_some() {
            let td: Vec<f32> = (0..opts.batch).map(|i| (i % 7) as f32 * 0.1).collect();
            let (m, s) = time_it(opts.seconds / 2.0, 20, || {
                buf.update_priorities(&batch.indices, &td)
                    .expect("valid indices");
            });
            line += &format!("  update {:.1} us/batch", s * 1e6 / m as f64);
        }
        println!("{line}");
    }
    Ok(())
}

/// Pushes random episodes of `steps` steps (shorter when the random goal is reached) until the
/// ring has wrapped; returns the number of pushes.
fn fill(buf: &mut ReplayBuffer, steps: u64) -> anyhow::Result<u64> {
    let d = buf.dims();
    let goal = buf.goal_space();
    let mut r = rng::stream(0, "bench-buffer-data", 0);
    let draw = |n: usize, r: &mut crate::rng::Rng| -> Vec<f32> {
        (0..n).map(|_| r.gen_range(-1.0..1.0)).collect()
    };
    let mut pushes = 0;
    while buf.rows_written() <= buf.capacity() as u64 {
        let desired = draw(d.goal, &mut r);
        let mut obs = GoalObs {
            observation: draw(d.obs, &mut r),
            achieved_goal: draw(d.goal, &mut r),
            desired_goal: desired.clone(),
        };
        for s in 0..steps {
            let next = GoalObs {
                observation: draw(d.obs, &mut r),
                achieved_goal: draw(d.goal, &mut r),
                desired_goal: desired.clone(),
            };
            let action = draw(d.action, &mut r);
            let reward = goal.compute_reward(&next.achieved_goal, &desired);
            let terminated = reward == 1.0;
            buf.push(&Transition {
                obs: &obs,
                action: &action,
                reward,
                next_obs: &next,
                terminated,
                truncated: !terminated && s + 1 == steps,
            })?;
            pushes += 1;
            obs = next;
            if terminated {
                break;
            }
        }
        buf.end_episode();
    }
    Ok(pushes)
}

/// Gives every transition a priority of its own, as after training for a while.
fn spread_priorities(buf: &mut ReplayBuffer) -> anyhow::Result<()> {
    let mut r = rng::stream(0, "bench-buffer-td", 0);
    let slots: Vec<usize> = (0..buf.capacity()).collect();
    let td: Vec<f32> = slots.iter().map(|_| r.gen::<f32>().powi(2) * 5.0).collect();
    buf.update_priorities(&slots, &td)?;
    Ok(())
}
