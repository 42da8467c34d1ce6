//! The whole CQN and DecQN update against the tensor operations its loops replaced (6637cb9),
//! bit for bit.

use super::*;
use crate::agent::cqn::config::{Loss, Preset};
use crate::agent::cqn::descent::tests::{reference_descend, reference_input};

/// The level rows of `x` at `centres` [L, B, D] as 6637cb9 built them.
fn reference_rows(c: &Cqn, x: &Tensor, centres: &[f32]) -> Tensor {
    let (l, n, d) = (c.cfg.levels, x.size()[0], c.action_dim as i64);
    let prev = Tensor::of_slice(centres).reshape(&[l as i64, n, d]);
    let rows: Vec<Tensor> = (0..l)
        .map(|v| reference_input(l, x, &prev.get(v as i64), v))
        .collect();
    Tensor::cat(&rows, 0)
}

/// Q [L, B, D] of `q_all` [L B, D, bins] at the bins `idx`, by `gather`.
fn reference_gather(c: &Cqn, q_all: &Tensor, idx: &[i64]) -> Tensor {
    let (l, d, k) = (c.cfg.levels as i64, c.action_dim as i64, c.cfg.bins as i64);
    let at = Tensor::of_slice(idx).reshape(&[l, -1, d, 1]);
    q_all
        .reshape(&[l, -1, d, k])
        .gather(-1, &at, false)
        .squeeze_dim(-1)
}

/// `t` [B] shaped to broadcast over levels (and, per dimension, over D).
fn by_row(mean: bool, t: Tensor) -> Tensor {
    if mean {
        t.reshape(&[1, -1])
    } else {
        t.reshape(&[1, -1, 1])
    }
}

/// The targets as 6637cb9 computed them.
fn reference_targets(c: &Cqn, bt: &BatchTensors, discount: Option<&[f32]>) -> Tensor {
    let disc = match discount {
        Some(g) => Tensor::of_slice(g),
        None => Tensor::full(&[bt.size as i64], c.cfg.gamma, tch::kind::FLOAT_CPU),
    };
    let shape = [c.cfg.levels as i64, bt.size as i64, c.action_dim as i64];
    let lv = c.levels();
    let q_next = if c.cfg.double_q {
        let (idx, centres, _) = reference_descend(lv, &c.online, &bt.x_next);
        let idx: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
        let rows = reference_rows(c, &bt.x_next, &centres);
        let q = passes::forward(&c.target, &rows, &mut Workspace::default(), false);
        reference_gather(c, &q, &idx)
    } else {
        Tensor::of_slice(&reference_descend(lv, &c.target, &bt.x_next).2).reshape(&shape)
    };
    let mean = Aggregation::Mean == c.cfg.aggregation;
    let q_next = if mean {
        q_next.mean_dim(Some(&[-1i64][..]), false, Kind::Float)
    } else {
        q_next
    };
    let keep: Tensor = (1.0 - &bt.done) * disc;
    by_row(mean, bt.reward.shallow_clone()) + by_row(mean, keep) * q_next
}

/// The update as 6637cb9 wrote it, in LibTorch operations (targets, loss, gradient by bin),
/// around the same passes and optimizer: the reference for the loops' bits.
fn reference_update(c: &mut Cqn, batch: &Batch, discount: Option<&[f32]>) -> (f64, Vec<f32>) {
    let _guard = tch::no_grad_guard();
    let dims = (c.obs_dim, c.goal_dim, c.action_dim);
    let bt = BatchTensors::new("cqn", batch, dims).unwrap();
    let (l, n, d, k) = (c.cfg.levels, bt.size, c.action_dim, c.cfg.bins);
    let shape = [l as i64, n as i64, d as i64];
    let mean = Aggregation::Mean == c.cfg.aggregation;
    let y = reference_targets(c, &bt, discount);
    let (idx, centres) = c.encode_actions(&batch.action, n);
    let idx: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
    let mut ws = Workspace::default();
    let rows = reference_rows(c, &bt.x, &centres);
    let q_all = passes::forward(&c.online, &rows, &mut ws, true);
    let q = reference_gather(c, &q_all, &idx);
    let q = if mean {
        q.mean_dim(Some(&[-1i64][..]), false, Kind::Float)
    } else {
        q
    };
    let err = &q - &y;
    let (value, slope) = match c.cfg.loss {
        Loss::Mse => (err.square(), &err * 2.0),
        Loss::Huber => {
            let delta = c.cfg.huber_delta;
            let a = err.abs();
            let small = a.clamp_max(delta);
            (
                &small * &small * 0.5 + (a - &small) * delta,
                err.clamp(-delta, delta),
            )
        }
    };
    let per_row = |t: &Tensor| {
        let dims: &[i64] = if mean { &[0] } else { &[0, 2] };
        t.mean_dim(Some(dims), false, Kind::Float)
    };
    let loss = match &bt.weights {
        Some(w) => (per_row(&value) * w).mean(Kind::Float),
        None => per_row(&value).mean(Kind::Float),
    };
    let terms = (if mean { l } else { l * d } * n) as f64;
    let scale = match &bt.weights {
        Some(w) => w / terms,
        None => Tensor::full(&[n as i64], 1.0 / terms, tch::kind::FLOAT_CPU),
    };
    let d_err = slope * by_row(mean, scale);
    let d_q = if mean {
        (d_err / d as f64).unsqueeze(-1).expand(&shape, false)
    } else {
        d_err
    };
    let d_all = Tensor::zeros(
        &[l as i64, n as i64, d as i64, k as i64],
        tch::kind::FLOAT_CPU,
    )
    .scatter(
        -1,
        &Tensor::of_slice(&idx).reshape(&[l as i64, n as i64, d as i64, 1]),
        &d_q.unsqueeze(-1).contiguous(),
    );
    let d_all = d_all.reshape(&[(l * n) as i64, d as i64, k as i64]);
    passes::backward(&c.online, &rows, &mut ws, &d_all, &c.grads[0]);
    c.opt.step_with(&c.grads);
    c.updates += 1;
    if c.updates.is_multiple_of(c.cfg.target_update_every as u64) {
        for (mut t, s) in c.target.parameters().into_iter().zip(c.online.parameters()) {
            if c.cfg.tau == 1.0 {
                t.copy_(&s);
            } else {
                let _ = t.lerp_(&s, c.cfg.tau);
            }
        }
    }
    (loss.double_value(&[]), to_vec(&per_row(&err.abs())))
}

fn batch(rng: &mut Rng, (n, o, g, a): (usize, usize, usize, usize), weighted: bool) -> Batch {
    let mut v = |len: usize, lo: f32, hi: f32| -> Vec<f32> {
        (0..len).map(|_| rng.gen_range(lo..hi)).collect()
    };
    let done = v(n, 0.0, 1.0).iter().map(|&u| f32::from(u < 0.2)).collect();
    Batch {
        size: n,
        obs_dim: o,
        goal_dim: g,
        action_dim: a,
        obs: v(n * o, -1.0, 1.0),
        action: v(n * a, -1.0, 1.0),
        reward: v(n, -1.0, 0.0),
        next_obs: v(n * o, -1.0, 1.0),
        desired_goal: v(n * g, -1.0, 1.0),
        done,
        weights: if weighted {
            v(n, 0.2, 1.5)
        } else {
            vec![1.0; n]
        },
        indices: (0..n).collect(),
        relabelled: vec![false; n],
    }
}

#[test]
fn updates_give_the_bits_of_the_tensor_operations_they_replaced() {
    let (n, o, g, a) = (6, 5, 2, 3);
    for (case, (preset, double_q, weighted, n_step)) in [
        (Preset::Cqn, true, false, false),
        (Preset::Cqn, false, true, true),
        (Preset::Decqn, true, true, true),
        (Preset::Decqn, false, false, false),
    ]
    .into_iter()
    .enumerate()
    {
        let cfg = CqnConfig {
            hidden: vec![16, 12],
            double_q,
            target_update_every: if preset == Preset::Decqn { 2 } else { 1 },
            ..CqnConfig::preset(preset)
        };
        let mut ours = Cqn::new(cfg.clone(), o, g, a, 7).unwrap();
        let mut theirs = Cqn::new(cfg, o, g, a, 7).unwrap();
        let mut rng = stream(case as u64, "test/cqn_update", 0);
        for step in 0..4 {
            let b = batch(&mut rng, (n, o, g, a), weighted);
            let disc: Vec<f32> = (0..n).map(|i| 0.9 - 0.05 * i as f32).collect();
            let disc = n_step.then_some(&disc[..]);
            let got = ours.update_with(&b, disc).unwrap();
            let (loss, td) = reference_update(&mut theirs, &b, disc);
            let what = format!("case {case}, step {step}");
            assert_eq!(got.loss.to_bits(), loss.to_bits(), "loss, {what}");
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got.td_errors), bits(&td), "TD errors, {what}");
            for (net, (x, y)) in [
                ("online", (&ours.online, &theirs.online)),
                ("target", (&ours.target, &theirs.target)),
            ] {
                for (p, q) in x.parameters().iter().zip(y.parameters()) {
                    assert_eq!(bits(&to_vec(p)), bits(&to_vec(&q)), "{net}, {what}");
                }
            }
        }
        let fresh = Cqn::new(ours.cfg.clone(), o, g, a, 7).unwrap();
        let moved = |x: &C2fNet| {
            x.parameters()
                .iter()
                .zip(fresh.online.parameters())
                .any(|(p, q)| to_vec(p) != to_vec(&q))
        };
        assert!(
            moved(&ours.online),
            "the updates moved the online net, case {case}"
        );
    }
}
