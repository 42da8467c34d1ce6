//! `runner bench agent <learner> --study-sizes`: each off-policy learner's gradient step at the
//! sizes the CPU studies run (configs/cpu_study.yaml; CQN and DecQN as configs/long_her.yaml),
//! its layer products' share of the f32 matmul rate against issue 35's goal (75%), the same
//! products timed alone (the floor the step can reach), and a training episode's time split
//! into env, acting, sampling and updates. Ratios come from one run; the update and the floor
//! use this thread's CPU time, the episode split wall time.

use super::agent::{paper_matmul_rate, time_updates, verdict};
use super::baselines::random_batch;
use super::{matmul_rate, measure, uniform_vec, Timing, PAPER_MATMUL};
use crate::agent::cqn::{Cqn, CqnConfig};
use crate::agent::off_policy::parse_off_policy;
use crate::agent::rbf_dqn::{RbfDqn, RbfDqnConfig};
use crate::agent::sac::{Sac, SacConfig};
use crate::agent::td3::{Td3, Td3Config};
use crate::agent::{BuildContext, Dims, RunLength};
use crate::buffer::Batch;
use crate::env::{Env, EnvConfig};
use crate::rng::{stream, Rng};
use anyhow::{anyhow, bail, Result};
use std::io::Write;
use std::time::Instant;
use tch::Tensor;

/// The learners this bench measures (`decqn` is the cqn learner's DecQN preset).
pub const STUDY_LEARNERS: &[&str] = &["rbf_dqn", "td3", "sac", "cqn", "decqn"];

/// Issue 35's goal: the layer products at >= 75% of the f32 matmul rate.
pub const GOAL: f64 = 0.75;

/// Rounds of the interleaved share: the reference product, then the step, in turn.
const ROUNDS: usize = 5;

const TASK: &str = "push_button";
const MAX_STEPS: usize = 100;
/// The run length the hyperparameters are checked against (cpu_study's).
const EPISODES: u64 = 500;

/// The study variant of `learner`: (its name in the study file, algorithm, hyperparameters).
fn variant(learner: &str) -> Result<(&'static str, &'static str, &'static str)> {
    Ok(match learner {
        "rbf_dqn" => (
            "cpu_study.yaml rbf_dqn_her",
            "rbf_dqn",
            "num_centroids: 100\nbeta: 1.0\nlr: 3.0e-4\nlr_location: 3.0e-5\n\
             value_hidden: [256, 256]\nlocation_hidden: [256]\nupdates_per_episode: 60\n\
             batch_size: 128\nlearning_starts: 1000\ngamma: 0.95\ndouble_q: true\n\
             exploration: gaussian\nnoise_std: 0.2\n\
             buffer: {capacity: 200000, her: {strategy: future, k: 4}}\n",
        ),
        "td3" => (
            "cpu_study.yaml td3_her",
            "td3",
            "gamma: 0.95\nbatch_size: 128\ntrain_freq: 5\ngradient_steps: 3\n\
             learning_starts: 1000\nnet_arch: [256, 256]\ntau: 0.05\n\
             buffer: {capacity: 200000, her: {strategy: future, k: 4}}\n\
             normalize: {enabled: true}\n",
        ),
        "sac" => (
            "cpu_study.yaml sac_her",
            "sac",
            "gamma: 0.95\nlr: 1.0e-3\nbatch_size: 128\ntrain_freq: 5\ngradient_steps: 3\n\
             learning_starts: 1000\nnet_arch: [256, 256]\ntau: 0.05\n\
             buffer: {capacity: 200000, her: {strategy: future, k: 4}}\n\
             normalize: {enabled: true}\n",
        ),
        "cqn" | "decqn" => (
            if learner == "cqn" {
                "long_her.yaml cqn_her"
            } else {
                "long_her.yaml decqn_her"
            },
            "cqn",
            if learner == "cqn" {
                "preset: cqn\nhidden: [256, 256]\ngamma: 0.95\nbatch_size: 128\ntrain_freq: 5\n\
                 gradient_steps: 3\nlearning_starts: 1000\n\
                 buffer: {capacity: 200000, her: {strategy: future, k: 4}}\n"
            } else {
                "preset: decqn\nhidden: [256, 256]\ngamma: 0.95\nbatch_size: 128\n\
                 train_freq: 5\ngradient_steps: 3\nlearning_starts: 1000\n\
                 buffer: {capacity: 200000, her: {strategy: future, k: 4}}\n"
            },
        ),
        other => bail!(
            "unknown learner '{other}' for --study-sizes; known: {}, all",
            STUDY_LEARNERS.join(", ")
        ),
    })
}

/// One pass of an MLP over a batch, as the learners run it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Pass {
    Forward,
    /// Forward, then every weight gradient and the gradients of every hidden activation.
    Train,
    /// Forward, then the input gradient only (an actor's loss through a critic).
    InputGradient,
}

/// A layer product: `x` (m x k) @ `w` (k x n), written into `out`.
struct Product {
    x: Tensor,
    w: Tensor,
    out: Tensor,
    macs: f64,
}

/// The products of `pass` through layers `sizes` over `rows` rows, in the layouts the
/// hand-written passes use: h W^T forward, d^T h for weight gradients, d W for the rest.
fn push_products(rng: &mut Rng, sizes: &[usize], rows: usize, pass: Pass, out: &mut Vec<Product>) {
    let mut add = |x: Tensor, w: Tensor| {
        let (m, k, n) = (x.size()[0], x.size()[1], w.size()[1]);
        let o = Tensor::zeros(&[m, n], tch::kind::FLOAT_CPU);
        out.push(Product {
            x,
            w,
            out: o,
            macs: (m * k * n) as f64,
        });
    };
    let mut mat = |r: usize, c: usize| {
        Tensor::of_slice(&uniform_vec(rng, r * c)).reshape(&[r as i64, c as i64])
    };
    let layers: Vec<(usize, usize)> = sizes.windows(2).map(|w| (w[0], w[1])).collect();
    let mut pending = Vec::new();
    for &(i, o) in &layers {
        pending.push((mat(rows, i), mat(o, i).tr()));
    }
    if pass != Pass::Forward {
        for (l, &(i, o)) in layers.iter().enumerate().rev() {
            if pass == Pass::Train {
                pending.push((mat(rows, o).tr(), mat(rows, i)));
            }
            if l > 0 || pass == Pass::InputGradient {
                pending.push((mat(rows, o), mat(o, i)));
            }
        }
    }
    for (x, w) in pending {
        add(x, w);
    }
}

/// The layer products of one update (averaged over `per` updates), built for the floor.
struct Floor {
    products: Vec<Product>,
    per: f64,
}

impl Floor {
    fn macs(&self) -> f64 {
        self.products.iter().map(|p| p.macs).sum::<f64>() / self.per
    }

    /// The products alone, per update.
    fn time(&self, secs: f64) -> Timing {
        let t = measure(secs, 3, || {
            for p in &self.products {
                let _ = p.x.mm_out(&p.out, &p.w);
            }
        });
        Timing {
            iters: t.iters,
            wall: t.wall / self.per,
            cpu: t.cpu.map(|c| c / self.per),
        }
    }
}

/// A study learner on its own (no buffer), for timing its gradient step.
enum Learner {
    Rbf(Box<RbfDqn>),
    Td3(Box<Td3>),
    Sac(Box<Sac>),
    Cqn(Box<Cqn>, Option<Vec<f32>>),
}

impl Learner {
    fn new(learner: &str, dims: Dims, run: RunLength) -> Result<(Learner, usize)> {
        let (_, algorithm, yaml) = variant(learner)?;
        let value: serde_yaml::Value = serde_yaml::from_str(yaml)?;
        let resolved = crate::agent::registry::resolve_hyperparameters(algorithm, &value, run)
            .map_err(|e| anyhow!("{learner}: {e}"))?;
        let (o, g, a) = (dims.obs, dims.goal, dims.action);
        let bad = |e: crate::agent::hyperparameters::HyperError| anyhow!("{learner}: {e}");
        Ok(match algorithm {
            "rbf_dqn" => {
                let (cfg, _) = parse_off_policy::<RbfDqnConfig>(&resolved, run, 1).map_err(bad)?;
                let b = cfg.batch_size;
                (
                    Learner::Rbf(Box::new(RbfDqn::new(cfg, o, g, a, 0).map_err(bad)?)),
                    b,
                )
            }
            "td3" => {
                let (cfg, _) = parse_off_policy::<Td3Config>(&resolved, run, 1).map_err(bad)?;
                let b = cfg.batch_size;
                (
                    Learner::Td3(Box::new(Td3::new(cfg, o, g, a, 0).map_err(bad)?)),
                    b,
                )
            }
            "sac" => {
                let (cfg, _) = parse_off_policy::<SacConfig>(&resolved, run, 1).map_err(bad)?;
                let b = cfg.batch_size;
                (
                    Learner::Sac(Box::new(Sac::new(cfg, o, g, a, 0).map_err(bad)?)),
                    b,
                )
            }
            _ => {
                let (cfg, _) = parse_off_policy::<CqnConfig>(&resolved, run, 1).map_err(bad)?;
                let b = cfg.batch_size;
                let discount =
                    (cfg.n_step > 1).then(|| vec![cfg.gamma.powi(cfg.n_step as i32) as f32; b]);
                (
                    Learner::Cqn(Box::new(Cqn::new(cfg, o, g, a, 0).map_err(bad)?), discount),
                    b,
                )
            }
        })
    }

    fn update(&mut self, batch: &Batch) -> Result<()> {
        match self {
            Learner::Rbf(l) => l.update(batch).map(|_| ())?,
            Learner::Td3(l) => l.update(batch).map(|_| ())?,
            Learner::Sac(l) => l.update(batch).map(|_| ())?,
            Learner::Cqn(l, d) => l.update_with(batch, d.as_deref()).map(|_| ())?,
        }
        Ok(())
    }

    /// Layer multiply-adds of one update (the learner's own count).
    fn macs(&self, b: usize) -> f64 {
        match self {
            Learner::Rbf(l) => l.update_matmul_macs(b) as f64,
            Learner::Td3(l) => l.update_macs(b),
            Learner::Sac(l) => l.update_macs(b),
            Learner::Cqn(l, _) => l.update_macs(b),
        }
    }

    /// What the update's network passes are, as layer sizes.
    fn floor(&self, rng: &mut Rng, dims: Dims, b: usize) -> Floor {
        let x = dims.obs + dims.goal;
        let a = dims.action;
        let sizes = |input: usize, hidden: &[usize], out: usize| {
            let mut s = vec![input];
            s.extend(hidden);
            s.push(out);
            s
        };
        let mut p = Vec::new();
        let mut per = 1.0;
        match self {
            Learner::Rbf(l) => {
                let c = l.config();
                let n = c.num_centroids;
                let value = sizes(x, &c.value_hidden, if c.dueling { n + 1 } else { n });
                let location = sizes(x, &c.location_hidden, n * a);
                let forwards = if c.double_q { 2 } else { 1 };
                for _ in 0..forwards {
                    push_products(rng, &value, b, Pass::Forward, &mut p);
                    push_products(rng, &location, b, Pass::Forward, &mut p);
                }
                push_products(rng, &value, b, Pass::Train, &mut p);
                push_products(rng, &location, b, Pass::Train, &mut p);
            }
            Learner::Td3(l) => {
                let c = l.config();
                let actor = sizes(x, &c.net_arch, a);
                let critic = sizes(x + a, &c.net_arch, 1);
                per = c.policy_delay as f64;
                for _ in 0..c.policy_delay {
                    push_products(rng, &actor, b, Pass::Forward, &mut p);
                    for _ in 0..c.n_critics {
                        push_products(rng, &critic, b, Pass::Forward, &mut p);
                        push_products(rng, &critic, b, Pass::Train, &mut p);
                    }
                }
                push_products(rng, &actor, b, Pass::Train, &mut p);
                push_products(rng, &critic, b, Pass::InputGradient, &mut p);
            }
            Learner::Sac(l) => {
                let c = l.config();
                let actor = sizes(x, &c.net_arch, 2 * a);
                let critic = sizes(x + a, &c.net_arch, 1);
                push_products(rng, &actor, b, Pass::Train, &mut p);
                push_products(rng, &actor, b, Pass::Forward, &mut p);
                for _ in 0..c.n_critics {
                    push_products(rng, &critic, b, Pass::Forward, &mut p);
                    push_products(rng, &critic, b, Pass::Train, &mut p);
                    push_products(rng, &critic, b, Pass::InputGradient, &mut p);
                }
            }
            Learner::Cqn(l, _) => {
                let c = l.config();
                let levels = c.levels;
                let net = sizes(x + a + levels, &c.hidden, a * c.bins);
                for _ in 0..levels {
                    push_products(rng, &net, b, Pass::Forward, &mut p);
                }
                if c.double_q {
                    push_products(rng, &net, levels * b, Pass::Forward, &mut p);
                }
                push_products(rng, &net, levels * b, Pass::Train, &mut p);
            }
        }
        Floor { products: p, per }
    }
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// Only the gradient steps of `learner` at its study sizes, for at least `secs` (for profiling
/// them apart from the rest of the bench).
pub fn time_updates_only(learner: &str, secs: f64) -> Result<Timing> {
    crate::system::configure_torch_threads(None);
    let info = crate::env::tasks::info(TASK)?;
    let dims = Dims {
        obs: info.obs_dim,
        goal: info.goal_dim,
        action: info.action_dim,
    };
    let run = RunLength {
        episodes: EPISODES,
        max_steps: MAX_STEPS,
    };
    let (mut l, b) = Learner::new(learner, dims, run)?;
    let mut rng = stream(0, "bench/study", 0);
    let batches: Vec<Batch> = (0..4).map(|_| random_batch(&mut rng, b, dims)).collect();
    time_updates(secs, &batches, |batch| l.update(batch))
}

/// The gradient step of `learner` at its study sizes: time, share of `rate`, and its products
/// alone. Returns the step's share of the rate.
fn study_update(
    learner: &str,
    dims: Dims,
    secs: f64,
    rate: f64,
    out: &mut dyn Write,
) -> Result<f64> {
    let run = RunLength {
        episodes: EPISODES,
        max_steps: MAX_STEPS,
    };
    let (mut l, b) = Learner::new(learner, dims, run)?;
    let mut rng = stream(0, "bench/study", 0);
    let batches: Vec<Batch> = (0..4).map(|_| random_batch(&mut rng, b, dims)).collect();
    let step = time_updates(secs, &batches, |batch| l.update(batch))?;
    let floor = l.floor(&mut rng, dims, b);
    let alone = floor.time(secs);
    let flops = 2.0 * l.macs(b);
    let share = flops / step.best() / rate;
    writeln!(
        out,
        "{learner} ({}): gradient step {}; {:.1} MFLOP of layer products at {:.1} GFLOP/s = \
         {:.0}% of the f32 matmul rate (goal >= {:.0}%): {}",
        variant(learner)?.0,
        step.show_ms(),
        flops * 1e-6,
        flops / step.best() * 1e-9,
        100.0 * share,
        100.0 * GOAL,
        verdict(share >= GOAL)
    )?;
    writeln!(
        out,
        "  its {} layer products alone ({:.1} MFLOP): {:.3} ms CPU = {:.0}% of the f32 matmul \
         rate; the step is {:.2}x its products, {}",
        floor.products.len() as f64 / floor.per,
        2.0 * floor.macs() * 1e-6,
        1e3 * alone.best(),
        100.0 * 2.0 * floor.macs() / alone.best() / rate,
        step.best() / alone.best(),
        outside_products(step.best(), alone.best())
    )?;
    // The reference product and the step in turn, so that the host's drift hits both alike.
    let mut mm_rng = stream(0, "bench/matmul", 0);
    let slice = secs / ROUNDS as f64;
    let mut shares = Vec::with_capacity(ROUNDS);
    for _ in 0..ROUNDS {
        let (reference, _) = matmul_rate(&mut mm_rng, PAPER_MATMUL, slice, 3);
        let s = time_updates(slice, &batches, |batch| l.update(batch))?;
        shares.push(flops / s.best() / reference);
    }
    let median = crate::experiment::rliable::median_of(&shares);
    writeln!(
        out,
        "  interleaved with the matmul, {ROUNDS} rounds: {:.0}% of its rate (median; rounds {}) \
         (goal >= {:.0}%): {}",
        100.0 * median,
        shares
            .iter()
            .map(|s| format!("{:.0}%", 100.0 * s))
            .collect::<Vec<_>>()
            .join(", "),
        100.0 * GOAL,
        verdict(median >= GOAL)
    )?;
    Ok(share)
}

/// The step's time outside its products, each timed separately: when the products alone took
/// longer (the host's speed drifted between the two timings), that is said, not a negative time.
fn outside_products(step: f64, alone: f64) -> String {
    if step >= alone {
        format!("{:.3} ms outside them", 1e3 * (step - alone))
    } else {
        format!(
            "none measurable outside them (the products alone took {:.3} ms longer than the \
             step: drift or noise between the two timings)",
            1e3 * (alone - step)
        )
    }
}

/// Wall seconds of training episodes, by part.
#[derive(Debug, Default, Clone, Copy)]
struct Split {
    env: f64,
    acting: f64,
    sampling: f64,
    updates: f64,
    /// Storing transitions and the rest of `observe` / `end_episode`.
    other: f64,
    steps: usize,
    gradient_steps: u64,
}

impl Split {
    /// Adds an episode's timed parts (its steps are counted apart, warm-up included).
    fn add_timed(&mut self, s: &Split) {
        self.env += s.env;
        self.acting += s.acting;
        self.sampling += s.sampling;
        self.updates += s.updates;
        self.other += s.other;
        self.gradient_steps += s.gradient_steps;
    }
}

/// One training episode (`episode` counts from 1), its wall time split by part.
fn timed_episode(
    env: &mut Env,
    agent: &mut dyn crate::agent::Agent,
    episode: u64,
) -> Result<Split> {
    let learned0 = agent.learning_time().unwrap_or_default();
    let mut s = Split::default();
    let t = Instant::now();
    let mut obs = env.reset(episode - 1)?;
    s.env += t.elapsed().as_secs_f64();
    loop {
        let t = Instant::now();
        let action = agent.act(&obs, true);
        let t1 = Instant::now();
        let step = env.step(&action)?;
        let t2 = Instant::now();
        let stats = agent.observe(&crate::buffer::Transition {
            obs: &obs,
            action: &action,
            reward: step.reward,
            next_obs: &step.obs,
            terminated: step.terminated,
            truncated: step.truncated,
        })?;
        s.acting += (t1 - t).as_secs_f64();
        s.env += (t2 - t1).as_secs_f64();
        s.other += t2.elapsed().as_secs_f64();
        s.gradient_steps += stats.gradient_steps;
        s.steps += 1;
        let end = step.terminated || step.truncated;
        obs = step.obs;
        if end {
            break;
        }
    }
    let t = Instant::now();
    s.gradient_steps += agent.end_episode(episode)?.gradient_steps;
    s.other += t.elapsed().as_secs_f64();
    let learned = agent.learning_time().unwrap_or_default();
    s.sampling = learned.sampling - learned0.sampling;
    s.updates = learned.updates - learned0.updates;
    s.other -= s.sampling + s.updates;
    Ok(s)
}

/// Training episodes of the study variant on push_button (HER, normalisation as the study):
/// untimed until updates start, then at least 3 episodes and `secs` seconds, split by part.
fn episode_split(learner: &str, secs: f64, out: &mut dyn Write) -> Result<()> {
    let (_, algorithm, yaml) = variant(learner)?;
    let mut cfg = EnvConfig::new(TASK);
    cfg.max_steps = MAX_STEPS;
    let mut env = Env::new(&cfg)?;
    let ctx = BuildContext {
        dims: Dims {
            obs: env.obs_dim(),
            goal: env.goal_dim(),
            action: env.action_dim(),
        },
        goal_space: env.goal_space(),
        seed: 0,
        episodes: EPISODES,
        max_steps: MAX_STEPS,
    };
    let value: serde_yaml::Value = serde_yaml::from_str(yaml)?;
    let resolved =
        crate::agent::registry::resolve_hyperparameters(algorithm, &value, ctx.run_length())
            .map_err(|e| anyhow!("{learner}: {e}"))?;
    let starts = resolved
        .get("learning_starts")
        .and_then(serde_yaml::Value::as_u64)
        .unwrap_or(0) as usize;
    let mut agent = crate::agent::registry::build(algorithm, &resolved, &ctx)
        .map_err(|e| anyhow!("{learner}: {e}"))?;
    let (mut total, mut episode) = (Split::default(), 0u64);
    let mut timed = 0u64;
    let began = Instant::now();
    let mut began_timing = None;
    loop {
        let warm = total.steps < starts;
        if !warm && began_timing.is_none() {
            began_timing = Some(Instant::now());
        }
        episode += 1;
        let s = timed_episode(&mut env, agent.as_mut(), episode)?;
        total.steps += s.steps;
        if warm {
            if began.elapsed().as_secs_f64() > 600.0 {
                bail!("{learner}: updates did not start within 10 minutes");
            }
            continue;
        }
        total.add_timed(&s);
        timed += 1;
        let elapsed = began_timing.map_or(0.0, |t| t.elapsed().as_secs_f64());
        if timed >= 3 && elapsed >= secs {
            break;
        }
    }
    let k = timed as f64;
    let sum = total.env + total.acting + total.sampling + total.updates + total.other;
    let part = |x: f64| format!("{:.3} s ({:.0}%)", x / k, 100.0 * x / sum);
    writeln!(
        out,
        "  training episode on {TASK} (mean of {timed} after the warm-up, wall; {:.0} gradient \
         steps per episode): {:.3} s = env {}, acting {}, sampling {}, updates {}, storing and \
         other {}",
        total.gradient_steps as f64 / k,
        sum / k,
        part(total.env),
        part(total.acting),
        part(total.sampling),
        part(total.updates),
        part(total.other)
    )?;
    Ok(())
}

/// `runner bench agent <learner> --study-sizes`; `learner` may be `all`.
pub fn run(learner: &str, secs: f64, out: &mut dyn Write) -> Result<()> {
    if !(secs.is_finite() && secs > 0.0) {
        bail!("--seconds must be a positive number, got {secs}");
    }
    let learners: Vec<&str> = if learner == "all" {
        STUDY_LEARNERS.to_vec()
    } else {
        variant(learner)?;
        vec![learner]
    };
    crate::system::configure_torch_threads(None);
    let info = crate::env::tasks::info(TASK)?;
    let dims = Dims {
        obs: info.obs_dim,
        goal: info.goal_dim,
        action: info.action_dim,
    };
    writeln!(
        out,
        "study sizes, networks sized for {TASK} (obs {} + goal {}, action {}), LibTorch threads \
         {}; load average at the start {}",
        dims.obs,
        dims.goal,
        dims.action,
        tch::get_num_threads(),
        load_average()
    )?;
    let rate = paper_matmul_rate(secs, out)?;
    for l in learners {
        study_update(l, dims, secs, rate, out)?;
        episode_split(l, secs, out)?;
    }
    writeln!(out, "load average at the end {}", load_average())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::outside_products;

    #[test]
    fn time_outside_the_products_is_never_negative() {
        assert_eq!(outside_products(5.38e-3, 4.6e-3), "0.780 ms outside them");
        let drift = outside_products(4.5e-3, 4.6e-3);
        assert!(
            drift.starts_with("none measurable outside them (the products alone took 0.100 ms"),
            "{drift}"
        );
        assert_eq!(outside_products(4.6e-3, 4.6e-3), "0.000 ms outside them");
    }
}
