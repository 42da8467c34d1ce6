//! `runner bench agent <learner>`: a learner's gradient step and acting at the paper's settings,
//! its hot kernels against their plain-tensor formulations, and its FLOP rate against the
//! machine's matmul rate, all measured in the same run.
//!
//! Every timing is reported as wall time and as this thread's on-CPU time (Linux
//! `/proc/thread-self/schedstat`); ratios use CPU time when available, so that other processes
//! on a shared machine distort them less.

use super::{matmul_rate, measure, try_measure, Timing, PAPER_MATMUL};
use crate::agent::nn::layers::Precision;
use crate::agent::nn::rbf_kernel::{
    centroid_q_values, centroid_q_values_on, centroid_q_values_tensor, KernelPath,
};
use crate::agent::rbf_dqn::{RbfDqn, RbfDqnConfig};
use crate::buffer::Batch;
use crate::rng::{stream, Rng};
use anyhow::{bail, Result};
use rand::Rng as _;
use std::io::Write;
use tch::{Kind, Tensor};

/// Learners this bench knows.
pub const LEARNERS: &[&str] = &["rbf_dqn", "cqn"];

#[derive(Debug, Clone)]
pub struct AgentBenchOptions {
    /// Minimum seconds per measurement.
    pub seconds: f64,
    /// rbf_dqn: small networks and batches instead of the paper's settings, a quick check
    /// that every figure is produced (the goals are set for the paper's settings).
    pub small: bool,
}

impl Default for AgentBenchOptions {
    fn default() -> Self {
        AgentBenchOptions {
            seconds: 3.0,
            small: false,
        }
    }
}

/// The learner `--small` measures: the quick start's sizes (configs/quickstart.yaml).
fn small_rbf_config() -> RbfDqnConfig {
    RbfDqnConfig {
        num_centroids: 50,
        value_hidden: vec![64, 64],
        location_hidden: vec![64],
        batch_size: 64,
        ..RbfDqnConfig::default()
    }
}

/// bf16 FLOP/s of an (m x k) @ (k x n) product (inputs rounded to bf16 once), and its timing.
fn bf16_matmul_rate((m, k, n): (usize, usize, usize), seconds: f64) -> (f64, Timing) {
    let mut rng = stream(0, "bench/matmul_bf16", 0);
    let a = Tensor::of_slice(&super::uniform_vec(&mut rng, m * k))
        .reshape(&[m as i64, k as i64])
        .to_kind(Kind::BFloat16);
    let b = Tensor::of_slice(&super::uniform_vec(&mut rng, k * n))
        .reshape(&[k as i64, n as i64])
        .to_kind(Kind::BFloat16);
    let _ = a.mm(&b);
    let t = measure(seconds, 3, || {
        let _ = a.mm(&b);
    });
    (2.0 * (m * k * n) as f64 / t.best(), t)
}

/// [`PAPER_MATMUL`], the learner benches' reference, measured and printed; returns FLOP/s.
pub(super) fn paper_matmul_rate(secs: f64, out: &mut dyn Write) -> Result<f64> {
    let (rate, mm) = matmul_rate(&mut stream(0, "bench/matmul", 0), PAPER_MATMUL, secs, 3);
    writeln!(
        out,
        "matmul 256x512 @ 512x4000: {}, {:.1} GFLOP/s",
        mm.show_ms(),
        rate * 1e-9
    )?;
    Ok(rate)
}

/// One warm-up update, then updates over `batches` in turn for at least `secs`.
pub(super) fn time_updates<T, E>(
    secs: f64,
    batches: &[Batch],
    mut update: impl FnMut(&Batch) -> Result<T, E>,
) -> Result<Timing, E> {
    update(&batches[0])?;
    let mut i = 0;
    try_measure(secs, 3, || {
        i += 1;
        update(&batches[(i - 1) % batches.len()])
    })
}

/// "PASS" or "FAIL" beside a figure's goal.
pub(crate) fn verdict(pass: bool) -> &'static str {
    if pass {
        "PASS"
    } else {
        "FAIL"
    }
}

/// Runs the bench of `learner`, printing as it goes.
pub fn run(learner: &str, opts: &AgentBenchOptions, out: &mut dyn Write) -> Result<()> {
    if !(opts.seconds.is_finite() && opts.seconds > 0.0) {
        bail!("--seconds must be a positive number, got {}", opts.seconds);
    }
    if opts.small && learner != "rbf_dqn" {
        bail!("--small applies to rbf_dqn");
    }
    match learner {
        "rbf_dqn" => bench_rbf_dqn(opts, out),
        "cqn" => bench_cqn(opts, out),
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

/// What every `bench agent rbf_dqn` figure shares: the sizes, the rates they are set against.
struct RbfBench {
    base: RbfDqnConfig,
    secs: f64,
    obs_dim: usize,
    goal_dim: usize,
    action_dim: usize,
    f32_rate: f64,
    bf16_rate: f64,
    hardware: &'static str,
}

impl RbfBench {
    /// A learner at the bench's settings in `precision`.
    fn learner(&self, precision: Precision, double_q: bool) -> Result<RbfDqn> {
        let cfg = RbfDqnConfig {
            double_q,
            precision,
            ..self.base.clone()
        };
        let (o, g, a) = (self.obs_dim, self.goal_dim, self.action_dim);
        Ok(RbfDqn::new(cfg, o, g, a, 0)?)
    }

    /// The 4 random batches a step is timed on, in turn.
    fn batches(&self, rng: &mut Rng) -> Vec<Batch> {
        let (o, g, a) = (self.obs_dim, self.goal_dim, self.action_dim);
        (0..4)
            .map(|_| random_batch(rng, self.base.batch_size, o, g, a))
            .collect()
    }
}

fn bench_rbf_dqn(opts: &AgentBenchOptions, out: &mut dyn Write) -> Result<()> {
    crate::system::configure_torch_threads(None);
    let base = if opts.small {
        small_rbf_config()
    } else {
        RbfDqnConfig::default()
    };
    let (obs_dim, goal_dim, action_dim) = (27, 3, 8usize);
    write_rbf_header(opts, &base, (obs_dim, goal_dim, action_dim), out)?;
    let f32_rate = paper_matmul_rate(opts.seconds, out)?;
    let (bf16_rate, hardware) = write_bf16_rate(opts.seconds, f32_rate, out)?;
    let bench = RbfBench {
        base,
        secs: opts.seconds,
        obs_dim,
        goal_dim,
        action_dim,
        f32_rate,
        bf16_rate,
        hardware,
    };
    let mut rng = stream(0, "bench/rbf_kernel", 0);
    let kernel = bench_kernel(&bench, &mut rng, out)?;
    bench_gradient_steps(&bench, &kernel, &mut rng, out)?;
    let sizes = (obs_dim, goal_dim, action_dim);
    study_step(&mut rng, sizes, bench.secs, f32_rate, out)?;
    let updates = if opts.small { 20 } else { 1000 };
    bf16_q_drift(&mut rng, sizes, updates, out)
}

fn write_rbf_header(
    opts: &AgentBenchOptions,
    cfg: &RbfDqnConfig,
    (obs_dim, goal_dim, a): (usize, usize, usize),
    out: &mut dyn Write,
) -> Result<()> {
    let (n, b) = (cfg.num_centroids, cfg.batch_size);
    writeln!(
        out,
        "rbf_dqn at {}: N {n}, A {a}, B {b}, S {} (obs {obs_dim} + goal \
         {goal_dim}), beta {}, LibTorch threads {}; kernel paths on this CPU: {} (runtime \
         detection; the binary targets x86-64 baseline); ratios use on-CPU time",
        if opts.small {
            "small settings (--small: the goals are for the paper's)"
        } else {
            "the paper's settings"
        },
        obs_dim + goal_dim,
        cfg.beta,
        tch::get_num_threads(),
        KernelPath::available()
            .iter()
            .map(|p| p.name())
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    Ok(())
}

/// The bf16 matmul rate and which bf16 hardware this CPU has.
fn write_bf16_rate(secs: f64, rate: f64, out: &mut dyn Write) -> Result<(f64, &'static str)> {
    let (bf16_rate, bf16_mm) = bf16_matmul_rate((256, 512, 4000), secs);
    let hardware = crate::system::bf16_hardware();
    writeln!(
        out,
        "matmul 256x512 @ 512x4000 in bf16 (f32 accumulation, LibTorch/oneDNN): {}, {:.1} GFLOP/s \
         = {:.1}x the f32 rate; bf16 hardware: {}",
        bf16_mm.show_ms(),
        bf16_rate * 1e-9,
        bf16_rate / rate,
        if hardware.starts_with("none") {
            "NONE: this CPU has neither AMX nor AVX512-BF16, bf16 is emulated and gains nothing"
        } else {
            hardware
        }
    )?;
    Ok((bf16_rate, hardware))
}

/// The max over centroids: fused kernel against the plain-tensor formula on the same inputs,
/// then every kernel path on this CPU. Returns the fused kernel's timing.
fn bench_kernel(bench: &RbfBench, rng: &mut Rng, out: &mut dyn Write) -> Result<Timing> {
    let cfg = &bench.base;
    let (n, a, b, secs) = (
        cfg.num_centroids,
        bench.action_dim,
        cfg.batch_size,
        bench.secs,
    );
    let centroids = random_vec(rng, b * n * a, 0.76);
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
    let path = KernelPath::detect();
    let speedup = plain.best() / fused.best();
    writeln!(
        out,
        "target max over centroids (B {b}): fused kernel ({}) {}; tensor formula (cdist, \
         softmax, bmm) {}; max relative difference of max_j Q {:.1e}",
        path.name(),
        fused.show_ms(),
        plain.show_ms(),
        worst
    )?;
    let pairs = (b * n * (n - 1) / 2) as f64;
    let ns_per_pair = 1e9 * fused.best() / pairs;
    writeln!(
        out,
        "  [goal 1] kernel {ns_per_pair:.3} ns per centroid pair (goal <= 0.6): {}",
        verdict(ns_per_pair <= 0.6)
    )?;
    writeln!(
        out,
        "  [goal 1] kernel {speedup:.1}x the tensor formula (goal >= 40x; wall {:.1}x): {}",
        plain.wall / fused.wall,
        verdict(speedup >= 40.0)
    )?;
    write_kernel_paths(bench, &centroids, &values, pairs, out)?;
    Ok(fused)
}

/// The other kernel paths on a slice of the batch (ns per pair does not depend on B), and their
/// bits against the baseline path's.
fn write_kernel_paths(
    bench: &RbfBench,
    centroids: &[f32],
    values: &[f32],
    pairs: f64,
    out: &mut dyn Write,
) -> Result<()> {
    let cfg = &bench.base;
    let (n, a, b) = (cfg.num_centroids, bench.action_dim, cfg.batch_size);
    let beta = cfg.beta as f32;
    let bs = (b / 16).max(1);
    let (cs, vs) = (&centroids[..bs * n * a], &values[..bs * n]);
    let base_bits = centroid_q_values_on(KernelPath::Baseline, cs, vs, bs, n, a, beta);
    for p in KernelPath::available() {
        let q = centroid_q_values_on(p, cs, vs, bs, n, a, beta);
        let same = q
            .iter()
            .zip(&base_bits)
            .all(|(x, y)| x.to_bits() == y.to_bits());
        let t = measure(bench.secs / 3.0, 2, || {
            let _ = centroid_q_values_on(p, cs, vs, bs, n, a, beta);
        });
        writeln!(
            out,
            "  path {:<9} {:.3} ns per pair (B {bs}); bits identical to the baseline path: {}",
            p.name(),
            1e9 * t.best() / (pairs * bs as f64 / b as f64),
            if same { "yes" } else { "NO" }
        )?;
    }
    Ok(())
}

/// One gradient step in each precision (and double-Q in f32), and acting.
fn bench_gradient_steps(
    bench: &RbfBench,
    kernel: &Timing,
    rng: &mut Rng,
    out: &mut dyn Write,
) -> Result<()> {
    let (obs_dim, goal_dim) = (bench.obs_dim, bench.goal_dim);
    let b = bench.base.batch_size;
    let mut bf16_step = None;
    for (precision, double_q) in [
        (Precision::F32, false),
        (Precision::Bf16, false),
        (Precision::F32, true),
    ] {
        let mut learner = bench.learner(precision, double_q)?;
        let batches = bench.batches(rng);
        let step = time_updates(bench.secs, &batches, |batch| learner.update(batch))?;
        let flops = 2.0 * learner.update_matmul_macs(b) as f64;
        let achieved = flops / step.best();
        let layer_rate = if precision == Precision::Bf16 {
            bench.bf16_rate
        } else {
            bench.f32_rate
        };
        writeln!(
            out,
            "gradient step, {} layers{}: {}; {:.2} GFLOP of layer matmuls per step ({} \
             parameters) at {:.1} GFLOP/s = {:.0}% of the measured {} matmul rate; the fused \
             kernel is {:.0}% of the step",
            precision.name(),
            if double_q { ", double-Q" } else { "" },
            step.show_ms(),
            flops * 1e-9,
            learner.num_parameters(),
            achieved * 1e-9,
            100.0 * achieved / layer_rate,
            precision.name(),
            100.0 * kernel.best() / step.best()
        )?;
        match (precision, double_q) {
            (Precision::F32, false) => {
                let outside_kernel = flops / (step.best() - kernel.best()).max(1e-9);
                write_f32_goals(bench, &step, outside_kernel, out)?;
                let input = random_vec(rng, obs_dim + goal_dim, 1.0);
                let act = measure(bench.secs.min(1.0), 10, || {
                    let _ = learner.act(&input, false, 1);
                });
                writeln!(out, "greedy action (B 1, f32): {}", act.show_ms())?;
            }
            (Precision::Bf16, _) => bf16_step = Some(step),
            (Precision::F32, true) => {}
        }
    }
    let rounds = interleaved_bf16_ratios(bench, rng)?;
    write_bf16_goal(bench, &bf16_step.expect("timed"), &rounds, out)
}

/// The bf16 step over the f32 step in rounds that time the two learners in turn, so that the
/// machine's drift (other tenants of a VM) hits both alike.
fn interleaved_bf16_ratios(bench: &RbfBench, rng: &mut Rng) -> Result<Vec<f64>> {
    let mut f = bench.learner(Precision::F32, false)?;
    let mut h = bench.learner(Precision::Bf16, false)?;
    let batches = bench.batches(rng);
    let per_round = bench.secs / INTERLEAVED_ROUNDS as f64;
    let mut ratios = Vec::new();
    for _ in 0..INTERLEAVED_ROUNDS {
        let tf = time_updates(per_round, &batches, |batch| f.update(batch))?;
        let th = time_updates(per_round, &batches, |batch| h.update(batch))?;
        ratios.push(th.best() / tf.best());
    }
    Ok(ratios)
}

/// Rounds of [`interleaved_bf16_ratios`].
const INTERLEAVED_ROUNDS: usize = 5;

fn write_f32_goals(
    bench: &RbfBench,
    step: &Timing,
    outside_kernel: f64,
    out: &mut dyn Write,
) -> Result<()> {
    let rate = bench.f32_rate;
    writeln!(
        out,
        "  [goal 2] step without the kernel at {:.1} GFLOP/s = {:.0}% of the f32 \
         matmul rate (goal >= 75%): {}",
        outside_kernel * 1e-9,
        100.0 * outside_kernel / rate,
        verdict(outside_kernel >= 0.75 * rate)
    )?;
    writeln!(
        out,
        "  [goal 2] f32 gradient step {:.1} ms CPU (goal <= 90 ms): {}",
        1e3 * step.best(),
        verdict(step.best() <= 0.090)
    )?;
    Ok(())
}

fn write_bf16_goal(
    bench: &RbfBench,
    step: &Timing,
    rounds: &[f64],
    out: &mut dyn Write,
) -> Result<()> {
    writeln!(
        out,
        "  [goal 3] bf16 gradient step {:.1} ms CPU (goal <= 40 ms): {}{}",
        1e3 * step.best(),
        verdict(step.best() <= 0.040),
        if bench.hardware.starts_with("none") {
            "; this CPU has neither AMX nor AVX512-BF16: bf16 is emulated"
        } else {
            ""
        }
    )?;
    // Issue 35: the bf16 step against the f32 step, by the CPU's bf16 hardware.
    let ratio = crate::experiment::rliable::median_of(rounds);
    let shown: Vec<String> = rounds.iter().map(|r| format!("{r:.2}")).collect();
    let how = format!(
        "median of {} interleaved rounds: {}",
        rounds.len(),
        shown.join(", ")
    );
    let goal = match bench.hardware {
        "AMX-BF16" => Some(0.4),
        "AVX512-BF16" => Some(0.7),
        _ => None,
    };
    let judged = match goal {
        Some(g) => format!(
            "goal on {} <= {g}x): {}",
            bench.hardware,
            verdict(ratio <= g)
        ),
        None => "no goal without bf16 hardware)".to_string(),
    };
    writeln!(
        out,
        "  [goal 3] bf16 step {ratio:.2}x the f32 step ({how}; {judged}"
    )?;
    Ok(())
}

/// The gradient step at the sizes the CPU study runs (configs/cpu_study.yaml's rbf_dqn_her:
/// N 100, value [256, 256], location [256], B 128, beta 1, double-Q), with and without
/// double-Q: what a study's updates cost.
fn study_step(
    rng: &mut Rng,
    (obs, goal, act): (usize, usize, usize),
    secs: f64,
    rate: f64,
    out: &mut dyn Write,
) -> Result<()> {
    let mut study_f32_step = None;
    for (double_q, precision) in [
        (true, Precision::F32),
        (false, Precision::F32),
        (true, Precision::Bf16),
    ] {
        let cfg = RbfDqnConfig {
            num_centroids: 100,
            beta: 1.0,
            value_hidden: vec![256, 256],
            location_hidden: vec![256],
            batch_size: 128,
            double_q,
            precision,
            ..RbfDqnConfig::default()
        };
        let b = cfg.batch_size;
        let mut learner = RbfDqn::new(cfg, obs, goal, act, 0)?;
        let batches: Vec<Batch> = (0..4)
            .map(|_| random_batch(rng, b, obs, goal, act))
            .collect();
        let step = time_updates(secs, &batches, |batch| learner.update(batch))?;
        if precision == Precision::Bf16 {
            let f32_step: f64 = study_f32_step.expect("the f32 step is timed first");
            writeln!(
                out,
                "gradient step at the CPU study's sizes in bf16 (double-Q): {}; {:.2}x the f32 \
                 step",
                step.show_ms(),
                step.best() / f32_step
            )?;
            continue;
        }
        if double_q {
            study_f32_step = Some(step.best());
        }
        let flops = 2.0 * learner.update_matmul_macs(b) as f64;
        writeln!(
            out,
            "gradient step at the CPU study's sizes (cpu_study.yaml rbf_dqn_her: N 100, value \
             [256, 256], location [256], B {b}{}): {}; {:.3} ms CPU per update, layer matmuls \
             at {:.0}% of the f32 matmul rate",
            if double_q {
                ", double-Q as the study"
            } else {
                ", without double-Q"
            },
            step.show_ms(),
            1e3 * step.best(),
            100.0 * flops / step.best() / rate
        )?;
    }
    Ok(())
}

/// Goal 4's Q-value figure: f32 and bf16 learners from the same start trained on the same
/// `updates` batches (1,000 but with `--small`) at the quick start's sizes
/// (configs/quickstart.yaml), then Q(s, a) of both on the same 256 states and actions.
fn bf16_q_drift(
    rng: &mut Rng,
    (obs, goal, act): (usize, usize, usize),
    updates: usize,
    out: &mut dyn Write,
) -> Result<()> {
    let batch = 64;
    let learner = |precision| {
        let cfg = RbfDqnConfig {
            num_centroids: 50,
            beta: 1.0,
            lr: 1e-3,
            lr_location: 1e-4,
            value_hidden: vec![64, 64],
            location_hidden: vec![64],
            batch_size: batch,
            gamma: 0.95,
            precision,
            ..RbfDqnConfig::default()
        };
        RbfDqn::new(cfg, obs, goal, act, 0)
    };
    let (mut f, mut h) = (learner(Precision::F32)?, learner(Precision::Bf16)?);
    for _ in 0..updates {
        let b = random_batch(rng, batch, obs, goal, act);
        f.update(&b)?;
        h.update(&b)?;
    }
    let (mut diff, mut size) = (0f64, 0f64);
    for _ in 0..256 {
        let input = random_vec(rng, obs + goal, 1.0);
        let action = random_vec(rng, act, 1.0);
        let (qf, qh) = (
            f.q_values(&input, &action)[0],
            h.q_values(&input, &action)[0],
        );
        diff += f64::from((qf - qh).abs());
        size += f64::from(qf.abs());
    }
    writeln!(
        out,
        "  [goal 4] Q after {updates} updates from the same start (quick start sizes, same \
         batches): mean |Q_f32 - Q_bf16| = {:.2e}, {:.2}% of mean |Q_f32| ({:.3}); the learning \
         comparison itself is configs/precision.yaml (not run by the bench)",
        diff / 256.0,
        100.0 * diff / size,
        size / 256.0
    )?;
    Ok(())
}

/// CQN and DecQN at their presets: gradient steps/s and layer FLOP rate against the f32 matmul
/// rate, beside RBF-DQN's gradient step at the same batch, all in this run.
fn bench_cqn(opts: &AgentBenchOptions, out: &mut dyn Write) -> Result<()> {
    use crate::agent::cqn::{Cqn, CqnConfig, Preset};
    crate::system::configure_torch_threads(None);
    let secs = opts.seconds;
    let (obs_dim, goal_dim, a) = (27, 3, 8usize);
    let b = CqnConfig::default().batch_size;
    writeln!(
        out,
        "cqn: B {b}, obs {obs_dim} + goal {goal_dim}, A {a}, LibTorch threads {}; ratios use \
         on-CPU time",
        tch::get_num_threads()
    )?;
    let rate = paper_matmul_rate(secs, out)?;
    let mut rng = stream(0, "bench/cqn", 0);
    let batches: Vec<Batch> = (0..4)
        .map(|_| random_batch(&mut rng, b, obs_dim, goal_dim, a))
        .collect();
    let discount = vec![0.99f32.powi(3); b];
    let mut steps_per_second = Vec::new();
    for preset in [Preset::Cqn, Preset::Decqn] {
        let cfg = CqnConfig::preset(preset);
        let n_step = cfg.n_step;
        let label = format!(
            "{} ({} level(s) x {} bins, hidden {:?}, {}-step)",
            match preset {
                Preset::Cqn => "cqn",
                Preset::Decqn => "decqn",
            },
            cfg.levels,
            cfg.bins,
            cfg.hidden,
            n_step
        );
        let mut learner = Cqn::new(cfg, obs_dim, goal_dim, a, 0)?;
        let disc = (n_step > 1).then_some(&discount[..]);
        let step = time_updates(secs, &batches, |batch| learner.update_with(batch, disc))?;
        let flops = 2.0 * learner.update_macs(b);
        let achieved = flops / step.best();
        writeln!(
            out,
            "{label} gradient step: {}; {:.0} steps/s; {:.3} GFLOP of layer matmuls per step \
             ({} parameters) at {:.1} GFLOP/s = {:.0}% of the measured matmul rate",
            step.show_ms(),
            1.0 / step.best(),
            flops * 1e-9,
            learner.num_parameters(),
            achieved * 1e-9,
            100.0 * achieved / rate
        )?;
        steps_per_second.push((label, 1.0 / step.best()));
    }
    let cfg = RbfDqnConfig {
        batch_size: b,
        ..RbfDqnConfig::default()
    };
    let mut rbf = RbfDqn::new(cfg, obs_dim, goal_dim, a, 0)?;
    let step = time_updates(secs, &batches, |batch| rbf.update(batch))?;
    let flops = 2.0 * rbf.update_matmul_macs(b) as f64;
    writeln!(
        out,
        "rbf_dqn (paper settings) gradient step at the same B {b}: {}; {:.0} steps/s; layer \
         matmuls at {:.1} GFLOP/s = {:.0}% of the measured matmul rate",
        step.show_ms(),
        1.0 / step.best(),
        flops / step.best() * 1e-9,
        100.0 * flops / step.best() / rate
    )?;
    for (label, sps) in steps_per_second {
        writeln!(
            out,
            "  {label}: {:.1}x RBF-DQN's gradient steps/s",
            sps * step.best()
        )?;
    }
    Ok(())
}
