//! CQN / DecQN proven against independent f64 computations: the Q-network (LayerNorm, SiLU,
//! dueling) read from the learner's parameters, the bin arithmetic, the level-by-level greedy
//! action as a brute-force search over every joint choice of bins, the n-step target and the
//! loss of one update on a hand-built batch, its parameter change against the finite-difference
//! gradient, AdamW's step, and the buffer's n-step returns with HER against a replay of the
//! stored episodes. Nothing here calls the learner's math.

// Rows index several parallel arrays of a batch at once.
#![allow(clippy::needless_range_loop)]

use crate::buffer_support;
use crate::proofs_support;

use panda_rl::agent::cqn::{Activation, Aggregation, BinValues, Cqn, CqnConfig, Loss};
use panda_rl::agent::nn::optim::{AdamW, ParamGroup};
use panda_rl::buffer::{Batch, BufferConfig, HerConfig, HerStrategy, PerConfig};
use panda_rl::rng::stream;
use panda_rl::store::checkpoint::Checkpoint;
use proofs_support::*;
use rand::Rng as _;
use std::collections::HashMap;
use tch::Tensor;

const OBS: usize = 3;
const GOAL: usize = 2;
const ACT: usize = 2;
const SEED: u64 = 7;
const GAMMA: f64 = 0.9;

/// A Q-network's parameters in f64 by name, read from `<prefix>/...`.
struct F64Net {
    p: HashMap<String, Vec<f64>>,
    order: Vec<String>,
    hidden: usize,
    layer_norm: bool,
    dueling: bool,
    silu: bool,
    bins: usize,
}

impl F64Net {
    fn read(values: &[(String, Vec<f32>)], prefix: &str, cfg: &CqnConfig) -> F64Net {
        let mut p = HashMap::new();
        let mut order = Vec::new();
        for (name, v) in values {
            if let Some(rest) = name.strip_prefix(&format!("{prefix}/")) {
                p.insert(rest.to_string(), f64s(v));
                order.push(rest.to_string());
            }
        }
        F64Net {
            hidden: (0..)
                .take_while(|l| p.contains_key(&format!("{l}/weight")))
                .count(),
            layer_norm: p.contains_key("norm0/weight"),
            dueling: p.contains_key("value/weight"),
            silu: cfg.activation == Activation::Silu,
            bins: cfg.bins,
            p,
            order,
        }
    }

    fn theta(&self) -> Vec<f64> {
        self.order.iter().flat_map(|n| self.p[n].clone()).collect()
    }

    fn with_theta(&self, theta: &[f64]) -> F64Net {
        let mut p = HashMap::new();
        let mut off = 0;
        for n in &self.order {
            let len = self.p[n].len();
            p.insert(n.clone(), theta[off..off + len].to_vec());
            off += len;
        }
        F64Net {
            p,
            order: self.order.clone(),
            ..*self
        }
    }

    fn linear(&self, name: &str, x: &[f64]) -> Vec<f64> {
        let w = &self.p[&format!("{name}/weight")];
        let b = &self.p[&format!("{name}/bias")];
        let i = x.len();
        (0..b.len())
            .map(|r| b[r] + (0..i).map(|c| w[r * i + c] * x[c]).sum::<f64>())
            .collect()
    }

    /// Q[d][b] for one input row.
    fn q(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let mut h = x.to_vec();
        for l in 0..self.hidden {
            h = self.linear(&l.to_string(), &h);
            if self.layer_norm {
                let n = h.len() as f64;
                let mean = h.iter().sum::<f64>() / n;
                let var = h.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
                let (w, b) = (
                    &self.p[&format!("norm{l}/weight")],
                    &self.p[&format!("norm{l}/bias")],
                );
                for (k, v) in h.iter_mut().enumerate() {
                    *v = (*v - mean) / (var + 1e-5).sqrt() * w[k] + b[k];
                }
            }
            for v in &mut h {
                *v = if self.silu {
                    *v / (1.0 + (-*v).exp())
                } else {
                    v.max(0.0)
                };
            }
        }
        let adv = self.linear("head", &h);
        let d = adv.len() / self.bins;
        let value = self.dueling.then(|| self.linear("value", &h));
        (0..d)
            .map(|j| {
                let a = &adv[j * self.bins..(j + 1) * self.bins];
                match &value {
                    None => a.to_vec(),
                    Some(v) => {
                        let m = a.iter().sum::<f64>() / a.len() as f64;
                        a.iter().map(|x| v[j] + x - m).collect()
                    }
                }
            })
            .collect()
    }
}

/// The interval of bin i of [lo, hi], clipped to [-1, 1].
fn zoom(lo: f64, hi: f64, i: usize, bins: usize) -> (f64, f64) {
    let s = (hi - lo) / bins as f64;
    (
        (lo + s * i as f64).max(-1.0),
        (lo + s * (i + 1) as f64).min(1.0),
    )
}

/// x ++ prev ++ onehot(level).
fn level_row(x: &[f64], prev: &[f64], level: usize, levels: usize) -> Vec<f64> {
    let mut r = x.to_vec();
    r.extend_from_slice(prev);
    r.extend((0..levels).map(|k| f64::from(u8::from(k == level))));
    r
}

/// Level by level, the joint choice of bins (all bins^D of them) with the largest sum of
/// per-dimension Q-values: (bins [level][dim], interval centres [level][dim], action).
fn brute_force_greedy(
    net: &F64Net,
    x: &[f64],
    cfg: &CqnConfig,
    d: usize,
) -> (Vec<Vec<usize>>, Vec<Vec<f64>>, Vec<f64>) {
    let mut lo = vec![-1.0; d];
    let mut hi = vec![1.0; d];
    let (mut idx, mut prevs) = (Vec::new(), Vec::new());
    for level in 0..cfg.levels {
        let prev: Vec<f64> = (0..d).map(|j| (lo[j] + hi[j]) / 2.0).collect();
        let q = net.q(&level_row(x, &prev, level, cfg.levels));
        let mut best = (f64::NEG_INFINITY, vec![0; d]);
        for code in 0..cfg.bins.pow(d as u32) {
            let choice: Vec<usize> = (0..d)
                .map(|j| code / cfg.bins.pow(j as u32) % cfg.bins)
                .collect();
            let score: f64 = (0..d).map(|j| q[j][choice[j]]).sum();
            if score > best.0 {
                best = (score, choice);
            }
        }
        for j in 0..d {
            (lo[j], hi[j]) = zoom(lo[j], hi[j], best.1[j], cfg.bins);
        }
        idx.push(best.1);
        prevs.push(prev);
    }
    let action = (0..d)
        .map(|j| match cfg.bin_values {
            BinValues::Grid => -1.0 + 2.0 * idx[0][j] as f64 / (cfg.bins - 1) as f64,
            BinValues::Intervals => (lo[j] + hi[j]) / 2.0,
        })
        .collect();
    (idx, prevs, action)
}

/// The bins [level] and interval centres [level] of one action value.
fn encode(a: f64, cfg: &CqnConfig) -> (Vec<usize>, Vec<f64>) {
    let top = cfg.bins - 1;
    if cfg.bin_values == BinValues::Grid {
        // Nearest grid value; a tie goes to the upper one.
        let i = ((a + 1.0) / 2.0 * top as f64 + 0.5).floor() as usize;
        return (vec![i.min(top)], vec![0.0]);
    }
    let (mut lo, mut hi) = (-1.0, 1.0);
    let (mut idx, mut prevs) = (Vec::new(), Vec::new());
    for _ in 0..cfg.levels {
        let s = (hi - lo) / cfg.bins as f64;
        let i = (((a - lo) / s).floor().max(0.0) as usize).min(top);
        prevs.push((lo + hi) / 2.0);
        idx.push(i);
        (lo, hi) = zoom(lo, hi, i, cfg.bins);
    }
    (idx, prevs)
}

fn small_config(
    levels: usize,
    bins: usize,
    values: BinValues,
    aggregation: Aggregation,
) -> CqnConfig {
    CqnConfig {
        levels,
        bins,
        bin_values: values,
        aggregation,
        hidden: vec![6, 5],
        lr: SGD_RATE * HUGE_EPS,
        adam_eps: HUGE_EPS,
        weight_decay: 0.0,
        gamma: GAMMA,
        tau: 0.3,
        target_update_every: 1,
        batch_size: 6,
        ..CqnConfig::default()
    }
}

/// A learner whose online and target nets are perturbed away from their (zero-head) init and
/// from each other.
fn perturbed(cfg: CqnConfig, action_dim: usize) -> Cqn {
    let mut l = Cqn::new(cfg, OBS, GOAL, action_dim, SEED).unwrap();
    let mut ck = Checkpoint::new();
    l.save(&mut ck, "p");
    perturb(&mut ck, "p/networks", "online", 0.4);
    perturb(&mut ck, "p/networks", "target", 0.25);
    l.load(&ck, "p").unwrap();
    l
}

/// The f64 loss of `online` on `b` against fixed targets `y` ([row][level][dim or one]), and
/// the per-row |TD error|.
fn f64_loss(online: &F64Net, b: &Batch, cfg: &CqnConfig, y: &[Vec<Vec<f64>>]) -> (f64, Vec<f64>) {
    let mut total = 0.0;
    let mut tds = Vec::new();
    for i in 0..b.size {
        let x = input(&b.obs, &b.desired_goal, i, OBS, GOAL);
        let enc: Vec<(Vec<usize>, Vec<f64>)> = (0..ACT)
            .map(|j| encode(f64::from(b.action[i * ACT + j]), cfg))
            .collect();
        let (mut l_sum, mut td_sum, mut count) = (0.0, 0.0, 0.0);
        for level in 0..cfg.levels {
            let prev: Vec<f64> = enc.iter().map(|(_, p)| p[level]).collect();
            let q = online.q(&level_row(&x, &prev, level, cfg.levels));
            let qa: Vec<f64> = (0..ACT).map(|j| q[j][enc[j].0[level]]).collect();
            let errs: Vec<f64> = match cfg.aggregation {
                Aggregation::Cqn => (0..ACT).map(|j| qa[j] - y[i][level][j]).collect(),
                Aggregation::Mean => vec![qa.iter().sum::<f64>() / ACT as f64 - y[i][level][0]],
            };
            for e in errs {
                l_sum += match cfg.loss {
                    Loss::Mse => e * e,
                    Loss::Huber if e.abs() <= cfg.huber_delta => 0.5 * e * e,
                    Loss::Huber => cfg.huber_delta * (e.abs() - 0.5 * cfg.huber_delta),
                };
                td_sum += e.abs();
                count += 1.0;
            }
        }
        total += f64::from(b.weights[i]) * l_sum / count;
        tds.push(td_sum / count);
    }
    (total / b.size as f64, tds)
}

/// y_{l,d} (CQN) or y_l (mean) of every row from the target net at the greedy action of the
/// online net (double Q) or of the target net.
fn f64_targets(
    online: &F64Net,
    target: &F64Net,
    b: &Batch,
    cfg: &CqnConfig,
    discount: Option<&[f32]>,
) -> Vec<Vec<Vec<f64>>> {
    (0..b.size)
        .map(|i| {
            let x = input(&b.next_obs, &b.desired_goal, i, OBS, GOAL);
            let chooser = if cfg.double_q { online } else { target };
            let (idx, prevs, _) = brute_force_greedy(chooser, &x, cfg, ACT);
            let keep = (1.0 - f64::from(b.done[i])) * discount.map_or(GAMMA, |d| f64::from(d[i]));
            (0..cfg.levels)
                .map(|level| {
                    let q = target.q(&level_row(&x, &prevs[level], level, cfg.levels));
                    let qn: Vec<f64> = (0..ACT).map(|j| q[j][idx[level][j]]).collect();
                    let r = f64::from(b.reward[i]);
                    match cfg.aggregation {
                        Aggregation::Cqn => qn.iter().map(|v| r + keep * v).collect(),
                        Aggregation::Mean => vec![r + keep * qn.iter().sum::<f64>() / ACT as f64],
                    }
                })
                .collect()
        })
        .collect()
}

fn settings() -> Vec<(&'static str, CqnConfig, Option<Vec<f32>>)> {
    let n_step = Some(vec![0.9, 0.81, 0.729, 0.9, 0.81, 0.729]);
    vec![
        (
            "cqn: 2 levels x 3 bins, per-dimension targets, MSE, double Q",
            small_config(2, 3, BinValues::Intervals, Aggregation::Cqn),
            None,
        ),
        (
            "decqn: 1 level x 2 grid bins, mean, Huber, double Q, n-step discounts",
            CqnConfig {
                loss: Loss::Huber,
                huber_delta: 0.05,
                ..small_config(1, 2, BinValues::Grid, Aggregation::Mean)
            },
            n_step.clone(),
        ),
        (
            "3 levels x 4 bins, mean, Huber, target-net argmax, dueling, ReLU, no LayerNorm",
            CqnConfig {
                loss: Loss::Huber,
                huber_delta: 0.2,
                double_q: false,
                dueling: true,
                activation: Activation::Relu,
                layer_norm: false,
                ..small_config(3, 4, BinValues::Intervals, Aggregation::Mean)
            },
            n_step,
        ),
        (
            "cqn with dueling and n-step discounts",
            CqnConfig {
                dueling: true,
                ..small_config(2, 3, BinValues::Intervals, Aggregation::Cqn)
            },
            Some(vec![0.5, 0.9, 0.25, 0.9, 0.81, 0.9]),
        ),
    ]
}

/// One update: its loss and |TD errors| equal the f64 ones, the online step is the SGD step
/// on the f64 gradient (targets held fixed), and the target moves by tau towards the new
/// online parameters.
#[test]
fn update_equals_the_f64_target_and_loss_and_steps_along_their_gradient() {
    for (what, cfg, discount) in settings() {
        for weighted in [false, true] {
            let what = format!("{what}, weighted {weighted}");
            let b = hand_batch(weighted);
            let mut l = perturbed(cfg.clone(), ACT);
            let p0 = l.parameter_values();
            let online = F64Net::read(&p0, "online", &cfg);
            let target = F64Net::read(&p0, "target", &cfg);
            assert_ne!(online.theta(), target.theta(), "{what}: nets must differ");
            let y = f64_targets(&online, &target, &b, &cfg, discount.as_deref());
            let (loss, tds) = f64_loss(&online, &b, &cfg, &y);
            let out = l.update_with(&b, discount.as_deref()).unwrap();
            assert_close(&format!("{what}: loss"), out.loss, loss, 1e-5);
            assert_eq!(out.td_errors.len(), b.size);
            for (i, (&got, want)) in out.td_errors.iter().zip(&tds).enumerate() {
                assert_close(&format!("{what}: |td| {i}"), f64::from(got), *want, 1e-5);
            }
            let theta0 = online.theta();
            let grad = fd_grad(|t| f64_loss(&online.with_theta(t), &b, &cfg, &y).0, &theta0);
            let p1 = l.parameter_values();
            let theta1 = F64Net::read(&p1, "online", &cfg).theta();
            assert_sgd_step(&what, &theta0, &theta1, &grad, SGD_RATE);
            let t0 = target.theta();
            let t1 = F64Net::read(&p1, "target", &cfg).theta();
            for k in 0..t0.len() {
                let want = t0[k] + 0.3 * (theta1[k] - t0[k]);
                assert!((t1[k] - want).abs() <= 1e-6, "{what}: target parameter {k}");
            }
        }
    }
}

/// The greedy action equals the level-by-level brute-force search over every joint choice of
/// bins, and acting without exploration draws nothing and returns it.
#[test]
fn greedy_action_equals_a_brute_force_search_over_the_bin_grid() {
    let cases = [
        (3, 3, BinValues::Intervals, 2),
        (2, 5, BinValues::Intervals, 3),
        (1, 2, BinValues::Grid, 3),
        (1, 4, BinValues::Grid, 2),
    ];
    for (levels, bins, values, d) in cases {
        let cfg = small_config(levels, bins, values, Aggregation::Cqn);
        let mut l = perturbed(cfg.clone(), d);
        let online = F64Net::read(&l.parameter_values(), "online", &cfg);
        let mut rng = stream(3, "cqn-test/inputs", 0);
        let mut distinct = std::collections::BTreeSet::new();
        for k in 0..40 {
            let x: Vec<f32> = (0..OBS + GOAL)
                .map(|_| rng.gen_range(-2.0f32..2.0))
                .collect();
            let (_, _, want) = brute_force_greedy(&online, &f64s(&x), &cfg, d);
            let got = l.greedy_action(&x);
            assert_eq!(got.len(), d);
            for j in 0..d {
                assert!(
                    (f64::from(got[j]) - want[j]).abs() <= 1e-6,
                    "levels {levels}, bins {bins}, input {k}: {got:?} vs brute force {want:?}"
                );
            }
            assert_eq!(l.act(&x, false, 0), got, "evaluation acts greedily");
            distinct.insert(format!("{got:?}"));
        }
        assert!(
            distinct.len() > 1,
            "levels {levels}, bins {bins}: one action for all inputs"
        );
    }
}

/// AdamW's first two steps on loss sum(c p) against torch.optim.AdamW's formulas in f64.
#[test]
fn adamw_steps_as_torch_adamw() {
    let (lr, wd, b1, b2, eps) = (0.01, 0.1, 0.9, 0.999, 1e-8);
    let p0 = [0.5f32, -1.5, 2.0];
    let c = [0.3f32, -0.7, 0.01];
    let p = Tensor::of_slice(&p0).set_requires_grad(true);
    let mut opt = AdamW::new(
        vec![ParamGroup::new(vec![p.shallow_clone()], lr)],
        b1,
        b2,
        eps,
        wd,
    );
    let (mut m, mut v) = ([0f64; 3], [0f64; 3]);
    let mut want: Vec<f64> = p0.iter().map(|&x| f64::from(x)).collect();
    for t in 1..=2 {
        opt.zero_grad();
        (&p * Tensor::of_slice(&c)).sum(tch::Kind::Float).backward();
        opt.step();
        for k in 0..3 {
            let g = f64::from(c[k]);
            want[k] *= 1.0 - lr * wd;
            m[k] = b1 * m[k] + (1.0 - b1) * g;
            v[k] = b2 * v[k] + (1.0 - b2) * g * g;
            let mh = m[k] / (1.0 - b1.powi(t));
            let vh = v[k] / (1.0 - b2.powi(t));
            want[k] -= lr * mh / (vh.sqrt() + eps);
        }
        let got = panda_rl::agent::nn::nets::to_vec(&p);
        for k in 0..3 {
            assert_close(&format!("step {t}, p{k}"), f64::from(got[k]), want[k], 1e-6);
        }
    }
    assert_eq!(opt.steps(), 2);
}

/// n-step returns from the buffer: every sampled row replayed from the stored episodes (states
/// say their episode and step, see `buffer_support`) with its goal: rewards summed with
/// gamma^k until the goal is reached or the stored steps end, next_obs m steps on, discount
/// gamma^m; the same rows and goals as one-step sampling with the same seed, whose batch
/// n_step 1 reproduces bit for bit.
#[test]
fn n_step_returns_with_her_replay_the_stored_episodes() {
    use buffer_support::*;
    let gamma = 0.9f64;
    let configs = [
        BufferConfig {
            capacity: 400,
            per: None,
            her: HerConfig {
                strategy: HerStrategy::Future,
                k: 4,
                ..HerConfig::default()
            },
        },
        BufferConfig {
            capacity: 400,
            per: Some(PerConfig::default()),
            her: HerConfig {
                strategy: HerStrategy::FinalFuture,
                k: 4,
                ..HerConfig::default()
            },
        },
        // Plain buffers also sample the open episode.
        BufferConfig {
            capacity: 400,
            ..BufferConfig::default()
        },
    ];
    for cfg in configs {
        let plain = cfg.her.strategy == HerStrategy::None && cfg.per.is_none();
        let fill = |buf: &mut panda_rl::buffer::ReplayBuffer| {
            let mut log = Log::default();
            for (len, success) in [(7, true), (9, false), (2, true), (5, false), (6, true)] {
                log.push_episode(buf, len, success);
            }
            if plain {
                for s in 0..4 {
                    push_step(buf, 5, s, 8, true);
                }
            }
            log
        };
        let mut a = buffer(cfg.clone(), 11);
        let mut one = buffer(cfg.clone(), 11);
        let log = fill(&mut a);
        fill(&mut one);
        for n_step in [1usize, 3, 5] {
            let (mut b, mut disc) = (Batch::default(), Vec::new());
            a.sample_n_step_into(200, None, n_step, gamma, &mut b, &mut disc)
                .unwrap();
            let b1 = one.sample(200).unwrap();
            if n_step == 1 {
                assert_eq!(b, b1, "n_step 1 is the one-step batch");
            }
            assert_eq!(b.obs, b1.obs, "same rows");
            assert_eq!(b.desired_goal, b1.desired_goal, "same goals");
            assert_eq!(disc.len(), b.size);
            let mut multi = 0;
            for i in 0..b.size {
                let (e, t) = (b.obs[3 * i] as u64, b.obs[3 * i + 1] as u64);
                // Stored steps of the episode (the open one has 4).
                let stored = log.len.get(e as usize).copied().unwrap_or(4);
                let goal = [b.desired_goal[2 * i], b.desired_goal[2 * i + 1]];
                let (mut ret, mut m, mut reached) = (0.0f64, 0u64, false);
                while m < n_step as u64 && t + m < stored && !reached {
                    // State t + m + 1 has achieved goal [e, t + m + 1].
                    reached = goal == [e as f32, (t + m + 1) as f32];
                    ret += gamma.powi(m as i32) * f64::from(u8::from(reached));
                    m += 1;
                }
                multi += usize::from(m > 1);
                let what =
                    format!("n_step {n_step}, row {i} (episode {e}, step {t}, goal {goal:?})");
                assert_eq!(b.reward[i], ret as f32, "{what}: return");
                assert_eq!(b.done[i], f32::from(u8::from(reached)), "{what}: done");
                assert_eq!(disc[i], gamma.powi(m as i32) as f32, "{what}: discount");
                assert_eq!(
                    &b.next_obs[3 * i..3 * i + 3],
                    &[e as f32, (t + m) as f32, 0.5],
                    "{what}: next_obs"
                );
            }
            if n_step > 1 {
                assert!(
                    multi > b.size / 3,
                    "n_step {n_step}: few multi-step rows ({multi})"
                );
            }
        }
        // Each n-step batch drew what a one-step batch draws: the generators are still in step.
        assert_eq!(a.sample(10).unwrap(), one.sample(10).unwrap());
    }
}

/// The zero-initialised head ties every bin: the greedy action is then the lowest bin at every
/// level, the centre of the first of bins^levels cells of [-1, 1].
#[test]
fn ties_go_to_the_lowest_bin() {
    let cfg = small_config(3, 5, BinValues::Intervals, Aggregation::Cqn);
    let l = Cqn::new(cfg, OBS, GOAL, ACT, SEED).unwrap();
    let a = l.greedy_action(&[0.3, -0.2, 0.1, 0.5, 0.9]);
    let cell = 2.0 / 125.0;
    for x in a {
        assert!((f64::from(x) - (-1.0 + cell / 2.0)).abs() < 1e-6, "{x}");
    }
}

/// A checkpoint restores every parameter and the optimizer state; one written for another grid
/// is refused naming its section, and the learner keeps its parameters.
#[test]
fn checkpoints_restore_exactly_and_refuse_another_architecture() {
    let cfg = small_config(2, 3, BinValues::Intervals, Aggregation::Cqn);
    let mut a = perturbed(cfg.clone(), ACT);
    a.update(&hand_batch(true)).unwrap();
    let mut ck = Checkpoint::new();
    a.save(&mut ck, "agent");
    let mut b = Cqn::new(cfg.clone(), OBS, GOAL, ACT, SEED + 1).unwrap();
    b.load(&ck, "agent").unwrap();
    assert_eq!(a.parameter_values(), b.parameter_values());
    assert_eq!(b.updates(), 1);
    let (ua, ub) = (
        a.update(&hand_batch(false)).unwrap(),
        b.update(&hand_batch(false)).unwrap(),
    );
    assert_eq!(
        ua.loss.to_bits(),
        ub.loss.to_bits(),
        "same state, same update"
    );
    assert_eq!(a.parameter_values(), b.parameter_values());
    let mut other = Cqn::new(
        CqnConfig {
            bins: 4,
            ..cfg.clone()
        },
        OBS,
        GOAL,
        ACT,
        SEED,
    )
    .unwrap();
    let before = other.parameter_values();
    let e = other.load(&ck, "agent").unwrap_err().to_string();
    assert!(e.contains("agent/learner") && e.contains("bins 3"), "{e}");
    assert_eq!(other.parameter_values(), before);
}
