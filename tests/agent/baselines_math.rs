//! The math under the baselines: squashed and plain Gaussian densities against their closed
//! forms, GAE on a hand-computed rollout, Polyak updates, orthogonal init, gradient clipping.

use panda_rl::agent::nn::gaussian::{
    diag_gaussian_entropy, diag_gaussian_log_prob, squashed_sample, squashed_sample_with,
    tanh_log_det, SquashCorrection,
};
use panda_rl::agent::nn::nets::{orthogonal, polyak_update, to_vec, Init, Mlp};
use panda_rl::agent::nn::optim::clip_grad_norm;
use panda_rl::agent::ppo::gae;
use panda_rl::rng::stream;
use std::f64::consts::PI;
use tch::{Kind, Tensor};

fn t2(rows: &[[f32; 2]]) -> Tensor {
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    Tensor::of_slice(&flat).reshape(&[rows.len() as i64, 2])
}

/// log N(u; m, s) - log(1 - tanh(u)^2), with log(1 - tanh^2 u) = -2 log cosh u, in f64.
fn squashed_closed_form(u: f64, m: f64, log_s: f64) -> f64 {
    let s = log_s.exp();
    let gauss = -0.5 * ((u - m) / s).powi(2) - log_s - 0.5 * (2.0 * PI).ln();
    gauss + 2.0 * u.cosh().ln()
}

#[test]
fn sb3s_tanh_correction_is_log_of_one_minus_a_squared_plus_its_epsilon() {
    // SB3's log p(a) = log N(u; m, s) - sum log(1 - a^2 + 1e-6), a = tanh(u), in f64: it equals
    // the exact density where the action is far from saturation and stays finite (bounded by
    // log 1e-6) where it saturates, unlike the exact correction.
    let mean = t2(&[[0.3, -0.2], [2.0, -1.0], [-3.0, 0.0]]);
    let log_std = t2(&[[-0.5, 0.2], [0.0, 0.7], [1.0, -1.5]]);
    let noise = t2(&[[0.7, -1.3], [7.0, 0.4], [-6.0, 2.5]]);
    let (a, got) = squashed_sample_with(&mean, &log_std, &noise, SquashCorrection::Sb3);
    let (a_exact, exact) = squashed_sample(&mean, &log_std, &noise);
    let a_exact_vals = to_vec(&a_exact);
    assert_eq!(to_vec(&a), a_exact_vals, "the same actions");
    let (got, exact) = (to_vec(&got), to_vec(&exact));
    let (m, s, z) = (to_vec(&mean), to_vec(&log_std), to_vec(&noise));
    for (row, &g) in got.iter().enumerate() {
        let mut want = 0.0;
        for j in 0..2 {
            let k = 2 * row + j;
            let (mk, sk) = (f64::from(m[k]), f64::from(s[k]));
            let u = mk + sk.exp() * f64::from(z[k]);
            let gauss = -0.5 * ((u - mk) / sk.exp()).powi(2) - sk - 0.5 * (2.0 * PI).ln();
            // From the f32 action, as SB3 computes it (near saturation one ulp of a is most of
            // 1 - a^2, so an f64 tanh would be another correction).
            let ak = f64::from(a_exact_vals[k]);
            assert!((ak - u.tanh()).abs() < 1e-6);
            want += gauss - ((1.0 - ak * ak) + 1e-6).ln();
        }
        let g = f64::from(g);
        assert!(
            (g - want).abs() <= 1e-3 * want.abs().max(1.0),
            "row {row}: {g} vs {want}"
        );
    }
    // Row 0 is far from saturation: both corrections agree; row 1 saturates (u = 9): they differ.
    assert!((got[0] - exact[0]).abs() < 1e-4, "{} {}", got[0], exact[0]);
    assert!((got[1] - exact[1]).abs() > 1.0, "{} {}", got[1], exact[1]);
}

#[test]
fn the_exact_squashed_sample_keeps_its_gradients_bits() {
    // SAC's actor loss is differentiated through the sample; autograd sums the gradient's
    // paths in the order the graph was built, so the exact correction must keep the order
    // log p first, then tanh (a switch that took the tanh first changed SAC's bytes).
    let grads = |reference: bool| {
        let mean = t2(&[[0.3, -0.2], [2.0, -1.0]]).set_requires_grad(true);
        let log_std = t2(&[[-0.5, 0.2], [0.0, 0.7]]).set_requires_grad(true);
        let noise = t2(&[[0.7, -1.3], [7.0, 0.4]]);
        let (a, log_prob) = if reference {
            let u = &mean + log_std.exp() * &noise;
            let lp = diag_gaussian_log_prob(&u, &mean, &log_std)
                - tanh_log_det(&u).sum_dim_intlist(&[-1i64][..], false, Kind::Float);
            (u.tanh(), lp)
        } else {
            squashed_sample_with(&mean, &log_std, &noise, SquashCorrection::Exact)
        };
        let loss = (a * 0.7).sum(Kind::Float) + (log_prob * 1.3).sum(Kind::Float);
        let g = Tensor::run_backward(&[&loss], &[&mean, &log_std], false, false);
        let bits = |t: &Tensor| to_vec(t).iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        (bits(&g[0]), bits(&g[1]))
    };
    assert_eq!(grads(false), grads(true));
}

#[test]
fn tanh_squashed_log_probabilities_equal_the_closed_form() {
    // Rows: ordinary values, a saturated draw (u = 9: 1 - tanh^2 is 6e-8, where a naive f32
    // log(1 - a^2) breaks down), a negative saturated draw and a tiny std.
    let mean = t2(&[[0.3, -0.2], [2.0, -1.0], [-3.0, 0.0], [0.1, 0.5]]);
    let log_std = t2(&[[-0.5, 0.2], [0.0, 0.7], [1.0, -1.5], [-4.0, -2.0]]);
    let noise = t2(&[[0.7, -1.3], [7.0, 0.4], [-6.0, 2.5], [1.5, -0.8]]);
    let (a, log_prob) = squashed_sample(&mean, &log_std, &noise);
    let (a, log_prob) = (to_vec(&a), to_vec(&log_prob));
    let (m, s, z) = (to_vec(&mean), to_vec(&log_std), to_vec(&noise));
    for (row, &got) in log_prob.iter().enumerate() {
        let mut expected = 0.0;
        for j in 0..2 {
            let k = 2 * row + j;
            let u = f64::from(m[k]) + f64::from(s[k]).exp() * f64::from(z[k]);
            expected += squashed_closed_form(u, f64::from(m[k]), f64::from(s[k]));
            assert!((f64::from(a[k]) - u.tanh()).abs() < 1e-6, "a = tanh(u)");
        }
        let got = f64::from(got);
        assert!(
            (got - expected).abs() <= 1e-4 * expected.abs().max(1.0),
            "row {row}: log p = {got}, closed form {expected}"
        );
    }
    // The stable correction itself, far into saturation (f32 tanh rounds to 1 there).
    let u = Tensor::of_slice(&[0.0f32, 1.0, -4.0, 15.0, -30.0]);
    for (got, &uu) in to_vec(&tanh_log_det(&u))
        .iter()
        .zip(&[0.0f64, 1.0, -4.0, 15.0, -30.0])
    {
        let want = -2.0 * uu.cosh().ln();
        assert!(
            (f64::from(*got) - want).abs() < 1e-4,
            "u {uu}: {got} vs {want}"
        );
    }
}

#[test]
fn tanh_squashed_density_integrates_to_one() {
    // p(a) on (-1, 1) for one dimension, evaluated by choosing the noise that maps to a.
    let (m, log_s) = (0.4f64, -0.3f64);
    let n = 20_000;
    let da = 2.0 / n as f64;
    let a: Vec<f64> = (0..n).map(|i| -1.0 + (i as f64 + 0.5) * da).collect();
    let noise: Vec<f32> = a
        .iter()
        .map(|x| ((x.atanh() - m) / log_s.exp()) as f32)
        .collect();
    let mean = Tensor::of_slice(&vec![m as f32; n]).reshape(&[n as i64, 1]);
    let log_std = Tensor::of_slice(&vec![log_s as f32; n]).reshape(&[n as i64, 1]);
    let z = Tensor::of_slice(&noise).reshape(&[n as i64, 1]);
    let (_, log_prob) = squashed_sample(&mean, &log_std, &z);
    let mass: f64 = to_vec(&log_prob)
        .iter()
        .map(|&l| f64::from(l).exp() * da)
        .sum();
    assert!((mass - 1.0).abs() < 2e-3, "total probability {mass}");
}

#[test]
fn diagonal_gaussian_log_density_and_entropy_equal_the_closed_form() {
    let x = t2(&[[0.5, -1.0], [2.0, 0.0]]);
    let mean = t2(&[[0.0, 0.0], [1.0, 1.0]]);
    // State-independent log std, broadcast over rows (as PPO uses it).
    let log_std = Tensor::of_slice(&[0.0f32, -0.5]);
    let lp = to_vec(&diag_gaussian_log_prob(&x, &mean, &log_std));
    let ls = [0.0f64, -0.5];
    let rows = [[0.5, -1.0, 0.0, 0.0], [2.0, 0.0, 1.0, 1.0]];
    for (r, row) in rows.iter().enumerate() {
        let mut want = 0.0;
        for j in 0..2 {
            let s = ls[j].exp();
            want += -0.5 * ((row[j] - row[2 + j]) / s).powi(2) - ls[j] - 0.5 * (2.0 * PI).ln();
        }
        assert!(
            (f64::from(lp[r]) - want).abs() < 1e-5,
            "{} vs {want}",
            lp[r]
        );
    }
    let h = diag_gaussian_entropy(&log_std).double_value(&[]);
    let want: f64 = ls.iter().map(|l| 0.5 + 0.5 * (2.0 * PI).ln() + l).sum();
    assert!((h - want).abs() < 1e-6, "{h} vs {want}");
}

#[test]
fn gae_matches_a_hand_computed_rollout() {
    // gamma 0.9, lambda 0.8 (gamma lambda = 0.72). Steps:
    //   0: mid-episode, V(s_1) = 0.6 is the next step's value
    //   1: truncated at the time limit: bootstrap V(s_2') = 0.7, then the recursion restarts
    //   2: mid-episode
    //   3: terminated with reward 1: V(s_4') = 0
    //   4: the rollout's last step, episode continues: bootstrap V(s_5) = 0.35
    let rewards = [0.0, 0.0, 0.0, 1.0, 0.0];
    let values = [0.5, 0.6, 0.4, 0.45, 0.3];
    let next_values = [0.6, 0.7, 0.45, 0.0, 0.35];
    let ends = [false, true, false, true, false];
    let (adv, ret) = gae(&rewards, &values, &next_values, &ends, 0.9, 0.8);
    // delta_4 = 0.9 * 0.35 - 0.3 = 0.015                      A_4 = 0.015
    // delta_3 = 1 - 0.45 = 0.55 (episode end)                  A_3 = 0.55
    // delta_2 = 0.9 * 0.45 - 0.4 = 0.005                       A_2 = 0.005 + 0.72 * 0.55 = 0.401
    // delta_1 = 0.9 * 0.7 - 0.6 = 0.03 (episode end)           A_1 = 0.03
    // delta_0 = 0.9 * 0.6 - 0.5 = 0.04                         A_0 = 0.04 + 0.72 * 0.03 = 0.0616
    let want_adv = [0.0616, 0.03, 0.401, 0.55, 0.015];
    let want_ret = [0.5616, 0.63, 0.801, 1.0, 0.315];
    for t in 0..5 {
        assert!(
            (f64::from(adv[t]) - want_adv[t]).abs() < 1e-6,
            "A_{t} {}",
            adv[t]
        );
        assert!(
            (f64::from(ret[t]) - want_ret[t]).abs() < 1e-6,
            "R_{t} {}",
            ret[t]
        );
    }
    // lambda = 1 and no episode ends: discounted returns minus values.
    let (adv, _) = gae(
        &[1.0, 0.0, 2.0],
        &[0.0; 3],
        &[0.0, 0.0, 4.0],
        &[false; 3],
        0.5,
        1.0,
    );
    assert_eq!(
        adv,
        vec![1.0 + 0.25 * (2.0 + 0.5 * 4.0), 0.5 * (2.0 + 0.5 * 4.0), 4.0]
    );
}

#[test]
fn polyak_update_moves_every_parameter_by_exactly_tau() {
    let online = Mlp::new(&[3, 8, 2], |_| Init::TorchDefault, &mut stream(1, "p", 0));
    let target = Mlp::new(&[3, 8, 2], |_| Init::TorchDefault, &mut stream(2, "p", 0));
    let before: Vec<Vec<f32>> = target.parameters().iter().map(to_vec).collect();
    let source: Vec<Vec<f32>> = online.parameters().iter().map(to_vec).collect();
    let tau = 0.005;
    polyak_update(&target, &online, tau);
    let mut moved = 0;
    for ((after, b), s) in target.parameters().iter().zip(&before).zip(&source) {
        for ((&x, &b), &s) in to_vec(after).iter().zip(b).zip(s) {
            let want = f64::from(b) + tau * (f64::from(s) - f64::from(b));
            // Exact up to f32 rounding of the step and the sum.
            assert!((f64::from(x) - want).abs() <= 2e-7 * b.abs().max(1e-3) as f64 + 1e-9);
            moved += (x != b) as usize;
        }
    }
    assert!(moved > 0);
    // The source is untouched.
    for (p, s) in online.parameters().iter().zip(&source) {
        assert_eq!(&to_vec(p), s);
    }
}

#[test]
fn orthogonal_init_gives_orthonormal_rows_or_columns_times_the_gain() {
    let mut rng = stream(3, "ortho", 0);
    for (rows, cols, gain) in [(64usize, 6usize, 2f64.sqrt()), (2, 64, 0.01), (16, 16, 1.0)] {
        let w = orthogonal(&mut rng, rows, cols, gain);
        let m = nalgebra::DMatrix::from_row_slice(rows, cols, &w).map(f64::from);
        let gram = if rows >= cols {
            m.transpose() * &m
        } else {
            &m * m.transpose()
        };
        let k = rows.min(cols);
        for i in 0..k {
            for j in 0..k {
                let want = if i == j { gain * gain } else { 0.0 };
                assert!(
                    (gram[(i, j)] - want).abs() < 1e-5 * gain * gain,
                    "{rows}x{cols}: gram[{i},{j}] = {}",
                    gram[(i, j)]
                );
            }
        }
    }
    // Same stream, same matrix; the layer init uses it with zero biases.
    let a = orthogonal(&mut stream(4, "o", 0), 5, 3, 1.0);
    assert_eq!(a, orthogonal(&mut stream(4, "o", 0), 5, 3, 1.0));
    let l = Mlp::new(
        &[3, 5],
        |_| Init::Orthogonal { gain: 1.0 },
        &mut stream(4, "o", 0),
    );
    assert_eq!(to_vec(&l.layers[0].weight), a);
    assert!(to_vec(&l.layers[0].bias).iter().all(|&b| b == 0.0));
}

#[test]
fn gradient_clipping_scales_the_joint_norm_to_the_limit() {
    let a = Tensor::of_slice(&[1.0f32, 2.0]).set_requires_grad(true);
    let b = Tensor::of_slice(&[2.0f32]).set_requires_grad(true);
    // Gradients: d/da = 2a = (2, 4), d/db = 4b = 8; joint norm sqrt(4 + 16 + 64) = sqrt(84).
    let loss = a.square().sum(Kind::Float) + (b.square() * 2.0).sum(Kind::Float);
    loss.backward();
    let norm = clip_grad_norm(&[a.shallow_clone(), b.shallow_clone()], 0.5);
    assert!((norm - 84f64.sqrt()).abs() < 1e-5, "{norm}");
    let ga = to_vec(&a.grad());
    let gb = to_vec(&b.grad());
    let scale = 0.5 / (84f64.sqrt() + 1e-6);
    for (g, want) in ga.iter().chain(&gb).zip([2.0, 4.0, 8.0]) {
        assert!((f64::from(*g) - want * scale).abs() < 1e-6, "{g}");
    }
    let joint: f64 = ga.iter().chain(&gb).map(|&g| f64::from(g).powi(2)).sum();
    assert!((joint.sqrt() - 0.5).abs() < 1e-5);
    // Below the limit nothing changes.
    let before = to_vec(&a.grad());
    let n = clip_grad_norm(&[a.shallow_clone()], 10.0);
    assert!(n < 10.0);
    assert_eq!(to_vec(&a.grad()), before);
}
