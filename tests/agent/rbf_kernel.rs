//! The fused max-over-centroids kernel against the plain-tensor formula, and the O(e^-beta)
//! property of taking the maximum over centroids only.

use panda_rl::agent::nn::rbf_kernel::{
    best_centroids, centroid_q_values, centroid_q_values_on, centroid_q_values_tensor, KernelPath,
    DIST_EPS,
};
use panda_rl::agent::rbf_dqn::{RbfDqn, RbfDqnConfig};
use panda_rl::rng::stream;
use rand::Rng as _;
use std::sync::Once;
use tch::Tensor;

fn setup() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| panda_rl::system::configure_torch_threads(None));
}

fn tensor_q(c: &[f32], v: &[f32], b: usize, n: usize, a: usize, beta: f64) -> Vec<f32> {
    let ct = Tensor::of_slice(c).reshape(&[b as i64, n as i64, a as i64]);
    let vt = Tensor::of_slice(v).reshape(&[b as i64, n as i64]);
    Vec::from(&centroid_q_values_tensor(&ct, &vt, beta))
}

/// Fused and tensor Q values for every centroid agree within 1e-5 relative: relative to |Q|
/// when the values share a sign (Q-values of 0/1 rewards are >= 0), relative to max |v| when
/// they do not (Q near 0 is a cancellation both formulas share).
#[test]
fn fused_kernel_equals_tensor_formula() {
    setup();
    let mut rng = stream(11, "kernel-test", 0);
    let shapes = [
        (1, 1, 1),
        (3, 2, 1),
        (4, 7, 3),
        (2, 9, 8),
        (5, 33, 2),
        (8, 100, 8),
        (2, 500, 8),
        (3, 64, 5),
        (2, 40, 11),
        (1, 17, 9),
    ];
    let mut worst_same_sign = 0f64;
    let mut worst_mixed = 0f64;
    for (case, &(b, n, a)) in shapes.iter().enumerate() {
        for &beta in &[0.05f64, 1.0, 10.0, 100.0] {
            // Spread centroids like the location head's tanh output, plus near-duplicates.
            let mut c: Vec<f32> = (0..b * n * a).map(|_| rng.gen_range(-1.0..1.0)).collect();
            if n > 2 {
                for s in 0..b {
                    for k in 0..a {
                        c[(s * n + 1) * a + k] = c[(s * n) * a + k] + 1e-4;
                    }
                }
            }
            for mixed in [false, true] {
                let v: Vec<f32> = (0..b * n)
                    .map(|_| {
                        if mixed {
                            rng.gen_range(-5.0..5.0)
                        } else {
                            rng.gen_range(20.0..100.0)
                        }
                    })
                    .collect();
                let fused = centroid_q_values(&c, &v, b, n, a, beta as f32);
                let plain = tensor_q(&c, &v, b, n, a, beta);
                for s in 0..b {
                    let scale = v[s * n..(s + 1) * n]
                        .iter()
                        .fold(0f64, |m, &x| m.max(f64::from(x).abs()));
                    for j in 0..n {
                        let (f, t) = (f64::from(fused[s * n + j]), f64::from(plain[s * n + j]));
                        let err = if mixed {
                            (f - t).abs() / scale
                        } else {
                            (f - t).abs() / t.abs()
                        };
                        assert!(
                            err <= 1e-5,
                            "case {case} (B {b}, N {n}, A {a}), beta {beta}, mixed {mixed}, \
                             state {s}, centroid {j}: fused {f} tensor {t}"
                        );
                        if mixed {
                            worst_mixed = worst_mixed.max(err);
                        } else {
                            worst_same_sign = worst_same_sign.max(err);
                        }
                    }
                    // The chosen centroid is a maximum of the tensor formula too.
                    let best = best_centroids(
                        &c[s * n * a..(s + 1) * n * a],
                        &v[s * n..(s + 1) * n],
                        1,
                        n,
                        a,
                        beta as f32,
                    );
                    let tmax = plain[s * n..(s + 1) * n]
                        .iter()
                        .fold(f32::NEG_INFINITY, |m, &x| m.max(x));
                    let picked = plain[s * n + best.index[0]];
                    assert!(f64::from(tmax - picked) <= 1e-5 * scale);
                    assert_eq!(best.q[0], fused[s * n + best.index[0]]);
                }
            }
        }
    }
    println!("worst relative error: same-sign {worst_same_sign:e}, mixed {worst_mixed:e}");
}

#[test]
fn fused_kernel_is_bitwise_reproducible() {
    let mut rng = stream(12, "kernel-test", 0);
    let (b, n, a) = (4, 77, 6);
    let c: Vec<f32> = (0..b * n * a).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let v: Vec<f32> = (0..b * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let q1 = centroid_q_values(&c, &v, b, n, a, 0.5);
    let q2 = centroid_q_values(&c, &v, b, n, a, 0.5);
    assert_eq!(
        q1.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        q2.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    // One state at a time (acting) gives the same bits as the batch.
    let q_one = centroid_q_values(&c[n * a..2 * n * a], &v[n..2 * n], 1, n, a, 0.5);
    assert_eq!(&q1[n..2 * n], &q_one[..]);
}

/// sum_i softmax_i(-beta sqrt(||a - c_i||^2 + 1e-7)) v_i in f64, sharing no code with the kernel.
fn f64_rbf_q(v: &[f32], c: &[f32], a: &[f32], beta: f64) -> f64 {
    let act = a.len();
    let logits: Vec<f64> = (0..v.len())
        .map(|i| {
            let d2: f64 = (0..act)
                .map(|k| (f64::from(a[k]) - f64::from(c[i * act + k])).powi(2))
                .sum();
            -beta * (d2 + 1e-7).sqrt()
        })
        .collect();
    let top = logits.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x));
    let w: Vec<f64> = logits.iter().map(|l| (l - top).exp()).collect();
    let total: f64 = w.iter().sum();
    w.iter()
        .zip(v)
        .map(|(w, &v)| w / total * f64::from(v))
        .sum()
}

/// Bound tested, for the centroid k with the largest value v_k: every Q(s, a) is a convex
/// combination of the v_i, so max_a Q(s, a) <= v_k, and
///   v_k - Q(s, a_k) = sum_{i != k} w_ki (v_k - v_i) <= (v_max - v_min) sum_{i != k} e^{-beta (d_ki - d_kk)}
/// (the denominator of w_ki is at least e^{-beta d_kk}). Hence
///   max over a dense grid of Q(s, a) <= max_j Q(s, a_j) + (v_max - v_min) sum_{i != k} e^{-beta (d_ki - d_kk)},
/// an O(e^-beta) gap for fixed centroids.
#[test]
fn centroid_maximum_is_within_the_exp_beta_bound_of_a_grid_search() {
    setup();
    // A dense grid over [-1, 1]^2.
    let steps = 161;
    let mut grid = Vec::with_capacity(2 * steps * steps);
    for i in 0..steps {
        for j in 0..steps {
            grid.push(-1.0 + 2.0 * i as f32 / (steps - 1) as f32);
            grid.push(-1.0 + 2.0 * j as f32 / (steps - 1) as f32);
        }
    }
    let mut rng = stream(13, "kernel-test", 0);
    for (seed, beta) in [(1u64, 5.0), (2, 20.0), (3, 50.0), (4, 100.0), (5, 200.0)] {
        let cfg = RbfDqnConfig {
            num_centroids: 12,
            beta,
            value_hidden: vec![32, 32],
            location_hidden: vec![32],
            ..RbfDqnConfig::default()
        };
        let net = RbfDqn::new(cfg, 4, 0, 2, seed).unwrap();
        let mut worst_gap_over_bound = f64::NEG_INFINITY;
        let (mut max_gap, mut max_bound) = (f64::NEG_INFINITY, 0f64);
        for _ in 0..6 {
            let input: Vec<f32> = (0..4).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let (c, v) = net.centroids_and_values(&input);
            let best = best_centroids(&c, &v, 1, 12, 2, beta as f32);
            let q_grid = net.q_values(&input, &grid);
            let grid_max = q_grid.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x));
            let (k, _) =
                v.iter().enumerate().fold(
                    (0, f32::NEG_INFINITY),
                    |b, (i, &x)| if x > b.1 { (i, x) } else { b },
                );
            let vmax = f64::from(v[k]);
            let vmin = v.iter().fold(f64::INFINITY, |m, &x| m.min(f64::from(x)));
            let d_kk = f64::from(DIST_EPS).sqrt();
            let tail: f64 = (0..12)
                .filter(|&i| i != k)
                .map(|i| {
                    let d2: f64 = (0..2)
                        .map(|t| f64::from(c[i * 2 + t] - c[k * 2 + t]).powi(2))
                        .sum();
                    (-beta * ((d2 + f64::from(DIST_EPS)).sqrt() - d_kk)).exp()
                })
                .sum();
            let bound = (vmax - vmin) * tail;
            // The other side: the kernel's maximum is the f64 maximum of the formula over the
            // centroids, so an overestimating kernel (which "gap <= bound" would let through)
            // fails here.
            let f64_max = (0..12)
                .map(|j| f64_rbf_q(&v, &c, &c[j * 2..j * 2 + 2], beta))
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (f64::from(best.q[0]) - f64_max).abs() <= 1e-5 * (vmax.abs() + 1.0),
                "beta {beta}: kernel max {} vs f64 max over centroids {f64_max}",
                best.q[0]
            );
            let gap = f64::from(grid_max) - f64::from(best.q[0]);
            // f32 slack for the grid evaluation.
            assert!(
                gap <= bound + 1e-5 * (vmax.abs() + 1.0),
                "beta {beta}: grid max {grid_max} exceeds centroid max {} by {gap}, bound {bound}",
                best.q[0]
            );
            worst_gap_over_bound = worst_gap_over_bound.max(gap - bound);
            max_gap = max_gap.max(gap);
            max_bound = max_bound.max(bound / (vmax - vmin));
            if beta >= 100.0 {
                // At large beta the bound itself is small: the centroid max is the max.
                assert!(bound < 0.05 * (vmax - vmin), "beta {beta}: bound {bound}");
            }
        }
        println!(
            "beta {beta}: largest grid-minus-centroid gap {max_gap:e}, largest bound / (vmax - vmin) \
             {max_bound:e}, worst gap - bound {worst_gap_over_bound:e}"
        );
    }
}

/// Every instruction-set path this machine has gives the baseline path's bits, in each of the
/// exponential's three regimes (small distances, no underflow, underflow), for action
/// dimensions with and without a compiled loop, N around the 16-lane chunk, near-duplicate
/// centroids and ties.
#[test]
fn every_cpu_path_gives_the_baseline_bits() {
    let paths = KernelPath::available();
    eprintln!("paths on this CPU: {paths:?}");
    assert_eq!(paths[0], KernelPath::Baseline);
    assert_eq!(KernelPath::detect(), *paths.last().unwrap());
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        assert_eq!(KernelPath::detect(), KernelPath::Avx512);
    }
    let mut rng = stream(12, "kernel-paths", 0);
    let mut compared = 0;
    for &(b, n, a) in &[
        (2, 1, 1),
        (2, 15, 2),
        (2, 16, 8),
        (2, 17, 8),
        (1, 33, 3),
        (1, 100, 8),
        (1, 47, 9),
        (1, 20, 12),
    ] {
        for &beta in &[0.05f32, 1.0, 30.0, 2000.0] {
            let mut c: Vec<f32> = (0..b * n * a).map(|_| rng.gen_range(-1.0..1.0)).collect();
            if n > 3 {
                // A near-duplicate and an exact duplicate.
                for k in 0..a {
                    c[a + k] = c[k] + 1e-5;
                    c[2 * a + k] = c[k];
                }
            }
            let v: Vec<f32> = (0..b * n).map(|_| rng.gen_range(-3.0..10.0)).collect();
            let base = centroid_q_values_on(KernelPath::Baseline, &c, &v, b, n, a, beta);
            assert!(base.iter().all(|q| q.is_finite()));
            for &path in &paths[1..] {
                let q = centroid_q_values_on(path, &c, &v, b, n, a, beta);
                for (j, (x, y)) in q.iter().zip(&base).enumerate() {
                    assert_eq!(
                        x.to_bits(),
                        y.to_bits(),
                        "{path:?} vs baseline at B {b} N {n} A {a} beta {beta}, entry {j}: {x} vs {y}"
                    );
                }
                compared += 1;
            }
        }
    }
    if paths.len() > 1 {
        assert_eq!(compared, 8 * 4 * (paths.len() - 1));
    }
}
