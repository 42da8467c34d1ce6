//! `runner bench agent td3|sac|ppo`: gradient steps per second of a baseline at its default
//! settings (sized for a study task), its layer FLOP rate, and that rate as a fraction of the
//! machine's f32 matmul rate measured in the same run; plus the cost of acting.
//!
//! Times are wall time and this thread's CPU time (`/proc/thread-self/schedstat`, when the
//! kernel reports it); rates and ratios use CPU time when available, so other processes on a
//! shared machine distort them less.

use super::{matmul_rate, measure, try_measure, uniform_vec, Timing};
use crate::agent::nn::gaussian::normal_vec;
use crate::agent::ppo::{Ppo, PpoConfig, Rollout};
use crate::agent::sac::{Sac, SacConfig};
use crate::agent::td3::{Td3, Td3Config};
use crate::agent::{Agent, Dims};
use crate::buffer::Batch;
use crate::env::GoalObs;
use crate::rng::{stream, Rng};
use anyhow::{anyhow, bail, Result};
use rand::Rng as _;
use std::io::Write;

/// Learners this bench knows.
pub const LEARNERS: &[&str] = &["td3", "sac", "ppo"];

#[derive(Debug, Clone)]
pub struct BaselineBenchOptions {
    /// Minimum seconds per measurement.
    pub seconds: f64,
    /// The task whose observation, goal and action sizes the networks get.
    pub task: String,
    /// td3, sac: stable-baselines3's gradient steps/s on this machine, for the goal's ratio.
    pub sb3_steps_per_second: Option<f64>,
}

impl Default for BaselineBenchOptions {
    fn default() -> Self {
        BaselineBenchOptions {
            seconds: 3.0,
            task: "push_button".into(),
            sb3_steps_per_second: None,
        }
    }
}

/// A batch of uniform inputs with sparse rewards and dones, for timing updates.
pub(super) fn random_batch(rng: &mut Rng, size: usize, d: Dims) -> Batch {
    Batch {
        size,
        obs_dim: d.obs,
        goal_dim: d.goal,
        action_dim: d.action,
        obs: uniform_vec(rng, size * d.obs),
        action: uniform_vec(rng, size * d.action),
        reward: (0..size).map(|_| f32::from(rng.gen_bool(0.1))).collect(),
        next_obs: uniform_vec(rng, size * d.obs),
        desired_goal: uniform_vec(rng, size * d.goal),
        done: (0..size).map(|_| f32::from(rng.gen_bool(0.05))).collect(),
        weights: vec![1.0; size],
        indices: (0..size).collect(),
        relabelled: vec![false; size],
    }
}

/// Runs the bench of `learner`, printing as it goes.
pub fn run(learner: &str, opts: &BaselineBenchOptions, out: &mut dyn Write) -> Result<()> {
    if !(opts.seconds.is_finite() && opts.seconds > 0.0) {
        bail!("--seconds must be a positive number, got {}", opts.seconds);
    }
    if let Some(s) = opts.sb3_steps_per_second {
        if !(s.is_finite() && s > 0.0) {
            bail!("--sb3-steps-per-second must be a positive number, got {s}");
        }
    }
    if !LEARNERS.contains(&learner) {
        bail!(
            "unknown learner '{learner}' for this bench; known: {}",
            LEARNERS.join(", ")
        );
    }
    let info = crate::env::tasks::info(&opts.task)?;
    let dims = Dims {
        obs: info.obs_dim,
        goal: info.goal_dim,
        action: info.action_dim,
    };
    crate::system::configure_torch_threads(None);
    let secs = opts.seconds;
    let mut rng = stream(0, "bench/baselines", 0);
    writeln!(
        out,
        "{learner} at its defaults, sized for {} (obs {}, goal {}, action {}); LibTorch threads {}",
        opts.task,
        dims.obs,
        dims.goal,
        dims.action,
        tch::get_num_threads()
    )?;
    let (rate, mm) = matmul_rate(&mut rng, (512, 512, 512), secs, 5);
    writeln!(
        out,
        "machine matmul 512x512 @ 512x512 (f32): {}, {:.2} GFLOP/s",
        mm.show(),
        rate * 1e-9
    )?;
    match learner {
        "td3" => bench_td3(dims, rate, secs, opts.sb3_steps_per_second, &mut rng, out),
        "sac" => bench_sac(dims, rate, secs, opts.sb3_steps_per_second, &mut rng, out),
        _ => bench_ppo(dims, rate, secs, &mut rng, out),
    }
}

fn report_step(
    out: &mut dyn Write,
    what: &str,
    step: Timing,
    macs: f64,
    params: usize,
    rate: f64,
) -> Result<()> {
    let flops = 2.0 * macs;
    let achieved = flops / step.best();
    writeln!(
        out,
        "{what}: {}; {:.0} gradient steps/s; {:.2} MFLOP of layer matmuls per step ({params} \
         parameters) at {:.2} GFLOP/s = {:.1}% of the measured matmul rate",
        step.show(),
        1.0 / step.best(),
        flops * 1e-6,
        achieved * 1e-9,
        100.0 * achieved / rate
    )?;
    Ok(())
}

/// A layer-shaped matmul (batch x in) @ (in x out): what the largest layer can reach.
fn layer_rate(
    out: &mut dyn Write,
    rng: &mut Rng,
    batch: usize,
    input: usize,
    output: usize,
    rate: f64,
    secs: f64,
) -> Result<()> {
    let (r, t) = matmul_rate(rng, (batch, input, output), secs.min(1.0), 5);
    writeln!(
        out,
        "  largest layer alone, {batch}x{input} @ {input}x{output}: {}, {:.2} GFLOP/s = {:.1}% \
         of the 512^3 rate",
        t.show(),
        r * 1e-9,
        100.0 * r / rate
    )?;
    Ok(())
}

/// Issue 15's goal for td3 and sac: at least this many times SB3's gradient steps/s.
pub const SB3_GOAL: f64 = 1.5;

/// The goal line: our steps/s (CPU time) against SB3's when given.
fn sb3_goal(out: &mut dyn Write, step: Timing, sb3: Option<f64>) -> Result<()> {
    let ours = 1.0 / step.best();
    match sb3 {
        Some(s) => {
            let ratio = ours / s;
            writeln!(
                out,
                "goal: >= {SB3_GOAL}x stable-baselines3's gradient steps/s: ours {ours:.1}/s, \
                 SB3 {s:.1}/s (given) = {ratio:.2}x: {}",
                super::agent::verdict(ratio >= SB3_GOAL)
            )?;
        }
        None => writeln!(
            out,
            "goal: >= {SB3_GOAL}x stable-baselines3's gradient steps/s: ours {ours:.1}/s; SB3 \
             not measured in this run (scripts/bench_sb3.sh measures it and passes \
             --sb3-steps-per-second)"
        )?,
    }
    Ok(())
}

fn bench_td3(
    dims: Dims,
    rate: f64,
    secs: f64,
    sb3: Option<f64>,
    rng: &mut Rng,
    out: &mut dyn Write,
) -> Result<()> {
    let cfg = Td3Config::default();
    writeln!(
        out,
        "td3: batch {}, net_arch {:?}, {} critics, policy_delay {}",
        cfg.batch_size, cfg.net_arch, cfg.n_critics, cfg.policy_delay
    )?;
    let b = cfg.batch_size;
    let mut learner = Td3::new(cfg.clone(), dims.obs, dims.goal, dims.action, 0)
        .map_err(|e| anyhow!("td3: {e}"))?;
    let batches: Vec<Batch> = (0..4).map(|_| random_batch(rng, b, dims)).collect();
    let mut i = 0;
    learner.update(&batches[0])?;
    let step = try_measure(secs, 4, || {
        i += 1;
        learner.update(&batches[(i - 1) % batches.len()])
    })?;
    report_step(
        out,
        "gradient step (mean over actor-delay cycles)",
        step,
        learner.update_macs(b),
        learner.num_parameters(),
        rate,
    )?;
    sb3_goal(out, step, sb3)?;
    let w = cfg.net_arch.iter().copied().max().unwrap_or(1);
    layer_rate(out, rng, b, w, w, rate, secs)?;
    let input = uniform_vec(rng, dims.obs + dims.goal);
    let greedy = measure(secs.min(1.0), 20, || {
        let _ = learner.act(&input, false, u64::MAX);
    });
    let noisy = measure(secs.min(1.0), 20, || {
        let _ = learner.act(&input, true, u64::MAX);
    });
    writeln!(
        out,
        "act (one input): greedy {}; with exploration noise {}",
        greedy.show(),
        noisy.show()
    )?;
    Ok(())
}

fn bench_sac(
    dims: Dims,
    rate: f64,
    secs: f64,
    sb3: Option<f64>,
    rng: &mut Rng,
    out: &mut dyn Write,
) -> Result<()> {
    let cfg = SacConfig::default();
    writeln!(
        out,
        "sac: batch {}, net_arch {:?}, {} critics, learned entropy coefficient",
        cfg.batch_size, cfg.net_arch, cfg.n_critics
    )?;
    let b = cfg.batch_size;
    let mut learner = Sac::new(cfg.clone(), dims.obs, dims.goal, dims.action, 0)
        .map_err(|e| anyhow!("sac: {e}"))?;
    let batches: Vec<Batch> = (0..4).map(|_| random_batch(rng, b, dims)).collect();
    let mut i = 0;
    learner.update(&batches[0])?;
    let step = try_measure(secs, 4, || {
        i += 1;
        learner.update(&batches[(i - 1) % batches.len()])
    })?;
    report_step(
        out,
        "gradient step",
        step,
        learner.update_macs(b),
        learner.num_parameters(),
        rate,
    )?;
    sb3_goal(out, step, sb3)?;
    let w = cfg.net_arch.iter().copied().max().unwrap_or(1);
    layer_rate(out, rng, b, w, w, rate, secs)?;
    let input = uniform_vec(rng, dims.obs + dims.goal);
    let greedy = measure(secs.min(1.0), 20, || {
        let _ = learner.act(&input, false, u64::MAX);
    });
    let sampled = measure(secs.min(1.0), 20, || {
        let _ = learner.act(&input, true, u64::MAX);
    });
    writeln!(
        out,
        "act (one input): greedy {}; sampled {}",
        greedy.show(),
        sampled.show()
    )?;
    Ok(())
}

fn synthetic_rollout(rng: &mut Rng, n: usize, dims: Dims) -> Rollout {
    let d = dims.obs + dims.goal;
    Rollout {
        inputs: uniform_vec(rng, n * d),
        actions: normal_vec(rng, n * dims.action),
        log_probs: (0..n).map(|_| rng.gen_range(-4.0f32..-1.0)).collect(),
        values: uniform_vec(rng, n),
        rewards: (0..n).map(|_| f32::from(rng.gen_bool(0.05))).collect(),
        next_values: uniform_vec(rng, n),
        episode_ends: (0..n).map(|i| i % 200 == 199).collect(),
    }
}

fn bench_ppo(dims: Dims, rate: f64, secs: f64, rng: &mut Rng, out: &mut dyn Write) -> Result<()> {
    let cfg = PpoConfig::default();
    let per_rollout = cfg.n_epochs * cfg.n_steps.div_ceil(cfg.batch_size);
    writeln!(
        out,
        "ppo: n_steps {}, batch {}, n_epochs {} ({per_rollout} gradient steps per rollout), \
         pi_net {:?}, vf_net {:?}",
        cfg.n_steps, cfg.batch_size, cfg.n_epochs, cfg.pi_net, cfg.vf_net
    )?;
    let mut ppo = Ppo::new(cfg.clone(), dims, 0).map_err(|e| anyhow!("ppo: {e}"))?;
    let rollout = synthetic_rollout(rng, cfg.n_steps, dims);
    let update = try_measure(secs, 2, || {
        ppo.set_rollout(rollout.clone())
            .and_then(|()| ppo.train_rollout())
    })?;
    let per_step = Timing {
        iters: update.iters * per_rollout as u64,
        wall: update.wall / per_rollout as f64,
        cpu: update.cpu.map(|c| c / per_rollout as f64),
    };
    writeln!(out, "rollout update: {}", update.show())?;
    report_step(
        out,
        "gradient step (minibatch)",
        per_step,
        ppo.minibatch_macs(),
        ppo.num_parameters(),
        rate,
    )?;
    let w = cfg.pi_net.iter().copied().max().unwrap_or(1);
    layer_rate(out, rng, cfg.batch_size, w, w, rate, secs)?;
    let obs = GoalObs {
        observation: uniform_vec(rng, dims.obs),
        achieved_goal: uniform_vec(rng, dims.goal),
        desired_goal: uniform_vec(rng, dims.goal),
    };
    let greedy = measure(secs.min(1.0), 20, || {
        let _ = ppo.act(&obs, false);
    });
    let mut fresh = Ppo::new(
        PpoConfig {
            n_steps: usize::MAX / 2,
            ..cfg
        },
        dims,
        0,
    )
    .map_err(|e| anyhow!("ppo: {e}"))?;
    let collect = try_measure(secs.min(1.0), 20, || {
        let a = fresh.act(&obs, true);
        let t = crate::buffer::Transition {
            obs: &obs,
            action: &a,
            reward: 0.0,
            next_obs: &obs,
            terminated: false,
            truncated: false,
        };
        fresh.observe(&t)
    })?;
    writeln!(
        out,
        "act (one input): greedy {}; exploring act + observe (rollout step) {}",
        greedy.show(),
        collect.show()
    )?;
    Ok(())
}
