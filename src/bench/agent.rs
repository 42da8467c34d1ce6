//! `runner bench agent <learner>`: a learner's gradient step and acting at the paper's settings,
//! its hot kernels against their plain-tensor formulations, and its FLOP rate against the
//! machine's matmul rate, all measured in the same run.
//!
//! Every timing is reported as wall time and as this thread's on-CPU time (Linux
//! `/proc/thread-self/schedstat`); ratios use CPU time when available, so that other processes
//! on a shared machine distort them less.

use super::{matmul_rate, measure, try_measure};
use crate::agent::rbf_dqn::{RbfDqn, RbfDqnConfig};
use crate::agent::rbf_kernel::{centroid_q_values, centroid_q_values_tensor};
use crate::buffer::Batch;
use crate::rng::{stream, Rng};
use anyhow::{bail, Result};
use rand::Rng as _;
use std::io::Write;
use tch::{Kind, Tensor};

/// Learners this bench knows.
pub const LEARNERS: &[&str] = &["rbf_dqn"];

#[derive(Debug, Clone)]
pub struct AgentBenchOptions {
    /// Minimum seconds per measurement.
    pub seconds: f64,
}

impl Default for AgentBenchOptions {
    fn default() -> Self {
        AgentBenchOptions { seconds: 3.0 }
    }
}

/// The widest vector extension this binary was compiled for (auto-vectorised loops use it).
fn simd_level() -> &'static str {
    if cfg!(target_feature = "avx512f") {
        "AVX-512"
    } else if cfg!(target_feature = "avx2") {
        "AVX2"
    } else if cfg!(target_feature = "sse2") {
        "SSE2 (x86-64 baseline)"
    } else {
        "the target's baseline"
    }
}

/// Runs the bench of `learner`, printing as it goes.
pub fn run(learner: &str, opts: &AgentBenchOptions, out: &mut dyn Write) -> Result<()> {
    if !(opts.seconds.is_finite() && opts.seconds > 0.0) {
        bail!("--seconds must be a positive number, got {}", opts.seconds);
    }
    match learner {
        "rbf_dqn" => bench_rbf_dqn(opts, out),
        other => bail!(
            "unknown learner '{other}' for `bench agent`; known: {}",
            LEARNERS.join(", ")
        ),
    }
}

fn random_vec(rng: &mut Rng, n: usize, bound: f32) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(-bound..bound)).collect()
}

fn random_batch(rng: &mut Rng, size: usize, obs: usize, goal: usize, act: usize) -> Batch {
    Batch {
        size,
        obs_dim: obs,
        goal_dim: goal,
        action_dim: act,
        obs: random_vec(rng, size * obs, 1.0),
        action: random_vec(rng, size * act, 1.0),
        reward: (0..size).map(|_| f32::from(rng.gen_bool(0.1))).collect(),
        next_obs: random_vec(rng, size * obs, 1.0),
        desired_goal: random_vec(rng, size * goal, 1.0),
        done: (0..size).map(|_| f32::from(rng.gen_bool(0.05))).collect(),
        weights: vec![1.0; size],
        indices: (0..size).collect(),
        relabelled: vec![false; size],
    }
}

fn bench_rbf_dqn(opts: &AgentBenchOptions, out: &mut dyn Write) -> Result<()> {
    crate::system::configure_torch_threads(None);
    let secs = opts.seconds;
    let (obs_dim, goal_dim) = (27, 3);
    let cfg = RbfDqnConfig::default();
    let (n, a, b) = (cfg.num_centroids, 8usize, cfg.batch_size);
    writeln!(
        out,
        "rbf_dqn at the paper's settings: N {n}, A {a}, B {b}, S {} (obs {obs_dim} + goal \
         {goal_dim}), beta {}, LibTorch threads {}; our code compiled for {}",
        obs_dim + goal_dim,
        cfg.beta,
        tch::get_num_threads(),
        simd_level()
    )?;

    let (rate, mm) = matmul_rate(&mut stream(0, "bench/matmul", 0), (256, 512, 4000), secs, 3);
    writeln!(
        out,
        "matmul 256x512 @ 512x4000: {}, {:.1} GFLOP/s",
        mm.show_ms(),
        rate * 1e-9
    )?;

    // The max over centroids: fused kernel vs the plain-tensor formula, same inputs.
    let mut rng = stream(0, "bench/rbf_kernel", 0);
    let centroids = random_vec(&mut rng, b * n * a, 0.76);
    let values: Vec<f32> = (0..b * n).map(|_| rng.gen_range(0.0..10.0)).collect();
    let beta = cfg.beta as f32;
    let fused_q = centroid_q_values(&centroids, &values, b, n, a, beta);
    let fused = measure(secs, 3, || {
        let _ = centroid_q_values(&centroids, &values, b, n, a, beta);
    });
    let ct = Tensor::of_slice(&centroids).reshape(&[b as i64, n as i64, a as i64]);
    let vt = Tensor::of_slice(&values).reshape(&[b as i64, n as i64]);
    let plain_q: Vec<f32> = Vec::from(
        &centroid_q_values_tensor(&ct, &vt, cfg.beta)
            .max_dim(1, false)
            .0
            .to_kind(Kind::Float),
    );
    let plain = measure(secs, 3, || {
        let _ = centroid_q_values_tensor(&ct, &vt, cfg.beta).max_dim(1, false);
    });
    let worst = fused_q
        .chunks_exact(n)
        .zip(&plain_q)
        .map(|(row, &p)| {
            let m = row.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x));
            (f64::from(m) - f64::from(p)).abs() / f64::from(p).abs()
        })
        .fold(0f64, f64::max);
    writeln!(
        out,
        "target max over centroids (B {b}): fused kernel {}; tensor formula (cdist, softmax, \
         bmm) {}; fused is {:.1}x faster (wall {:.1}x); max relative difference of max_j Q {:.1e}",
        fused.show_ms(),
        plain.show_ms(),
        plain.best() / fused.best(),
        plain.wall / fused.wall,
        worst
    )?;
    let pairs = (b * n * (n - 1) / 2) as f64;
    writeln!(
        out,
        "  fused kernel: {:.2} ns per centroid pair ({:.0}M pairs per batch)",
        1e9 * fused.best() / pairs,
        pairs * 1e-6
    )?;

    // One gradient step, and acting.
    for double_q in [false, true] {
        let cfg = RbfDqnConfig {
            double_q,
            ..RbfDqnConfig::default()
        };
        let mut learner = RbfDqn::new(cfg, obs_dim, goal_dim, a, 0)?;
        let batches: Vec<Batch> = (0..4)
            .map(|_| random_batch(&mut rng, b, obs_dim, goal_dim, a))
            .collect();
        learner.update(&batches[0])?;
        let mut i = 0;
        let step = try_measure(secs, 3, || {
            i += 1;
            learner.update(&batches[(i - 1) % batches.len()])
        })?;
        let flops = 2.0 * learner.update_matmul_macs(b) as f64;
        let achieved = flops / step.best();
        writeln!(
            out,
            "gradient step{}: {}; {:.2} GFLOP of layer matmuls per step ({} parameters) at \
             {:.1} GFLOP/s = {:.0}% of the measured matmul rate; the fused kernel is {:.0}% of the step",
            if double_q { " (double-Q)" } else { "" },
            step.show_ms(),
            flops * 1e-9,
            learner.num_parameters(),
            achieved * 1e-9,
            100.0 * achieved / rate,
            100.0 * fused.best() / step.best()
        )?;
        if !double_q {
            let input = random_vec(&mut rng, obs_dim + goal_dim, 1.0);
            let act = measure(secs.min(1.0), 10, || {
                let _ = learner.act(&input, false, 1);
            });
            writeln!(out, "greedy action (B 1): {}", act.show_ms())?;
        }
    }
    Ok(())
}
