//! The RBF-DQN maximum over centroids, Q(s, a_j) = sum_i w_ij v_i with
//! w_ij = softmax_i(-beta * sqrt(||a_j - a_i||^2 + 1e-7)), without the B x N x N weight tensor.
//!
//! One pass per state over the pairs i < j (the distance is symmetric): each pair's
//! exp(-beta * d_ij) is added to the numerator and denominator of both rows. Every d_ij >= d_ii
//! (the diagonal is the smallest distance), so exp(-beta * d) <= 1 and no running maximum is
//! needed: the softmax is the plain ratio and the common factor cancels. The coordinates are
//! scaled once by kappa = beta log2(e), so that exp(-beta d) = 2^-(kappa d) with kappa d the
//! distance of the scaled points (the 1e-7 scaled by kappa^2).
//!
//! Plain safe f32 loops laid out for auto-vectorisation: coordinates transposed so that the
//! loop over j reads contiguous memory in whole chunks of 16 centroids, the action dimension a
//! compile-time constant up to 8, row sums in fixed-width lane accumulators. The loops are
//! compiled once per [`KernelPath`] (AVX-512F, AVX2+FMA, the x86-64 baseline) by the
//! `#[target_feature]` functions of `simd`, chosen at run time. The order of every sum is
//! fixed and no multiply-add is fused, so every path gives the same bits.

pub use crate::agent::simd::KernelPath;
use crate::agent::simd::{self, ExpRange, Rows, CHUNK};
use tch::{Kind, Tensor};

/// The constant the reference adds under the square root.
pub const DIST_EPS: f32 = 1e-7;

/// Width of the accumulators of `max_abs`.
const LANES: usize = 8;

// Above this x, 2^-x is flushed to zero (2^-126 is the smallest normal f32).
use simd::EXP2_MAX_ARG;

/// 2^-x for x >= 0 (also accurate for small negative x), relative error below 3e-7; exactly 0
/// for x > 126. Split -x = n + f with n = round(-x), |f| <= 1/2 (exact), 2^f from its degree-6
/// Taylor polynomial in f ln 2, 2^n from the exponent bits; branch-free so that loops over it
/// vectorise.
#[inline(always)]
pub fn exp2_neg(x: f32) -> f32 {
    exp2_neg_kernel::<true>(x)
}

/// [`exp2_neg`]; without `FLUSH` the caller guarantees x <= 126 and the two selects that
/// handle larger x are left out.
#[inline(always)]
fn exp2_neg_kernel<const FLUSH: bool>(x: f32) -> f32 {
    // The constants are `simd`'s (one definition for every path); the polynomial's
    // degree-7 remainder is below 1.2e-7 relative.
    use simd::{C1, C2, C3, C4, C5, C6, ROUNDER};
    let xc = if FLUSH && x > EXP2_MAX_ARG {
        EXP2_MAX_ARG
    } else {
        x
    };
    let t = ROUNDER - xc;
    let n = t - ROUNDER; // round(-x)
    let g = xc + n; // -f
                    // Estrin's scheme (a shorter dependency chain than Horner's, so iterations overlap) with
                    // fused multiply-adds, exactly as the vector paths of `simd` evaluate it.
    let g2 = g * g;
    let g4 = g2 * g2;
    let p01 = g2.mul_add(C3.mul_add(g, C2), C1.mul_add(g, 1.0));
    let p = g4.mul_add(C6.mul_add(g2, C5.mul_add(g, C4)), p01);
    let n_int = t.to_bits().wrapping_sub(ROUNDER.to_bits()) as i32;
    let scale = f32::from_bits(((n_int + 127) as u32) << 23);
    if FLUSH && x > EXP2_MAX_ARG {
        0.0
    } else {
        p * scale
    }
}

/// 2^-x for 0 <= x <= 1/2 as the kernel computes it when every scaled distance is that small
/// (the paper's settings): a degree-4 polynomial, relative error below 1.6e-7.
pub fn exp2_neg_small(x: f32) -> f32 {
    let [c0, c1, c2, c3, c4] = simd::SMALL_EXP2;
    c4.mul_add(x, c3)
        .mul_add(x, c2)
        .mul_add(x, c1)
        .mul_add(x, c0)
}

/// Reusable buffers for [`centroid_q_values_into`].
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    /// Scaled centroids in chunks (see `state_q_values`).
    coords: Vec<f32>,
    /// Scaled centroids, N x A.
    scaled: Vec<f32>,
    values: Vec<f32>,
    num: Vec<f32>,
    den: Vec<f32>,
}

/// The best centroid of each state: its index and Q value.
#[derive(Debug, Clone, PartialEq)]
pub struct BestCentroids {
    pub q: Vec<f32>,
    pub index: Vec<usize>,
}

fn check_shapes(centroids: &[f32], values: &[f32], batch: usize, n: usize, a: usize) {
    assert!(n >= 1 && a >= 1, "rbf kernel: need N >= 1 and A >= 1");
    assert_eq!(
        centroids.len(),
        batch * n * a,
        "rbf kernel: centroids must be B x N x A"
    );
    assert_eq!(values.len(), batch * n, "rbf kernel: values must be B x N");
}

/// Q(s_b, a_bj) for every state b and centroid j, written to `out` (B x N, row-major).
/// `centroids` is B x N x A and `values` B x N, both row-major. Runs on the widest
/// [`KernelPath`] this CPU has; every path gives the same bits.
pub fn centroid_q_values(
    centroids: &[f32],
    values: &[f32],
    batch: usize,
    n: usize,
    a: usize,
    beta: f32,
) -> Vec<f32> {
    centroid_q_values_on(KernelPath::detect(), centroids, values, batch, n, a, beta)
}

/// [`centroid_q_values`] on a chosen path. Panics if this CPU lacks the path's features.
pub fn centroid_q_values_on(
    path: KernelPath,
    centroids: &[f32],
    values: &[f32],
    batch: usize,
    n: usize,
    a: usize,
    beta: f32,
) -> Vec<f32> {
    let mut out = vec![0f32; batch * n];
    let mut scratch = Scratch::default();
    let args = KernelArgs {
        centroids,
        values,
        batch,
        n,
        a,
        beta,
    };
    run_on(path, &args, &mut scratch, &mut out);
    out
}

/// [`centroid_q_values`] into caller-owned buffers.
#[allow(clippy::too_many_arguments)]
pub fn centroid_q_values_into(
    centroids: &[f32],
    values: &[f32],
    batch: usize,
    n: usize,
    a: usize,
    beta: f32,
    scratch: &mut Scratch,
    out: &mut [f32],
) {
    let args = KernelArgs {
        centroids,
        values,
        batch,
        n,
        a,
        beta,
    };
    run_on(KernelPath::detect(), &args, scratch, out);
}

fn run_on(path: KernelPath, args: &KernelArgs, scratch: &mut Scratch, out: &mut [f32]) {
    check_shapes(args.centroids, args.values, args.batch, args.n, args.a);
    assert_eq!(
        out.len(),
        args.batch * args.n,
        "rbf kernel: output must be B x N"
    );
    kernel(path, args, scratch, out);
}

/// The best centroid of each state (the first one on ties; NaN wins so that divergence shows).
pub fn best_centroids(
    centroids: &[f32],
    values: &[f32],
    batch: usize,
    n: usize,
    a: usize,
    beta: f32,
) -> BestCentroids {
    let q = centroid_q_values(centroids, values, batch, n, a, beta);
    let mut best = BestCentroids {
        q: Vec::with_capacity(batch),
        index: Vec::with_capacity(batch),
    };
    for row in q.chunks_exact(n) {
        let (i, v) = argmax(row);
        best.q.push(v);
        best.index.push(i);
    }
    best
}

/// Index and value of the largest entry: the first on ties, the first NaN if any.
pub fn argmax(row: &[f32]) -> (usize, f32) {
    let mut best = (0, row[0]);
    for (i, &v) in row.iter().enumerate() {
        if v.is_nan() {
            return (i, v);
        }
        if v > best.1 {
            best = (i, v);
        }
    }
    best
}

/// The kernel's inputs (shapes already checked).
struct KernelArgs<'a> {
    centroids: &'a [f32],
    values: &'a [f32],
    batch: usize,
    n: usize,
    a: usize,
    beta: f32,
}

fn kernel(path: KernelPath, args: &KernelArgs, scratch: &mut Scratch, out: &mut [f32]) {
    let (n, a) = (args.n, args.a);
    for b in 0..args.batch {
        state_q_values(
            path,
            &args.centroids[b * n * a..(b + 1) * n * a],
            &args.values[b * n..(b + 1) * n],
            n,
            a,
            args.beta,
            scratch,
            &mut out[b * n..(b + 1) * n],
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn state_q_values(
    path: KernelPath,
    centroids: &[f32],
    values: &[f32],
    n: usize,
    a: usize,
    beta: f32,
    s: &mut Scratch,
    out: &mut [f32],
) {
    // Scaled coordinates in chunks of CHUNK centroids, each chunk A rows of CHUNK lanes
    // (centroid j is lane j mod CHUNK of chunk j / CHUNK); the padding lanes are 0, with value 0.
    let padded = n.div_ceil(CHUNK) * CHUNK;
    let kappa = beta * std::f32::consts::LOG2_E;
    s.scaled.clear();
    s.scaled.extend(centroids.iter().map(|&x| kappa * x));
    s.coords.clear();
    s.coords.resize(a * padded, 0.0);
    for (j, c) in s.scaled.chunks_exact(a).enumerate() {
        let base = (j / CHUNK) * a * CHUNK + j % CHUNK;
        for (k, &x) in c.iter().enumerate() {
            s.coords[base + k * CHUNK] = x;
        }
    }
    s.values.clear();
    s.values.extend_from_slice(values);
    s.values.resize(padded, 0.0);
    s.num.clear();
    s.num.resize(padded, 0.0);
    s.den.clear();
    s.den.resize(padded, 0.0);

    let eps = kappa * kappa * DIST_EPS;
    // Every scaled distance is at most 2 sqrt(A) max |x| (plus the epsilon). Below 1/2 (the
    // paper's settings, beta 0.05 and actions in [-1, 1], give 0.41) the exponential is
    // [`exp2_neg_small`]; else when none can underflow it needs no flush-to-zero (one unit of
    // margin covers rounding; NaN inputs give NaN either way).
    let bound = 2.0 * (a as f32).sqrt() * max_abs(&s.scaled) + eps.sqrt();
    let range = if bound < 0.49 {
        ExpRange::Small
    } else if bound < EXP2_MAX_ARG - 1.0 {
        ExpRange::Normal
    } else {
        ExpRange::Any
    };
    let rows = Rows {
        scaled: &s.scaled,
        coords: &s.coords,
        values: &s.values,
        n,
        a,
        eps,
    };
    simd::pairs(path, &rows, range, &mut s.num, &mut s.den);
    for ((o, &nj), &dj) in out.iter_mut().zip(&s.num).zip(&s.den) {
        *o = nj / dj;
    }
}

/// max |x| over lane accumulators (vectorises, unlike a fold over `f32::max`).
fn max_abs(x: &[f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..LANES {
            let v = c[l].abs();
            acc[l] = if v > acc[l] { v } else { acc[l] };
        }
    }
    let mut m = 0f32;
    for &v in acc.iter().chain(rest) {
        let v = v.abs();
        m = if v > m { v } else { m };
    }
    m
}

/// The same Q values with plain tensors, as the reference writes them: cdist (computed
/// directly, not through the matmul expansion), softmax over i, bmm. Materialises B x N x N.
/// `centroids` B x N x A, `values` B x N; returns B x N.
pub fn centroid_q_values_tensor(centroids: &Tensor, values: &Tensor, beta: f64) -> Tensor {
    const DIRECT: i64 = 2; // donot_use_mm_for_euclid_dist
    let dist = Tensor::cdist(centroids, centroids, 2.0, DIRECT);
    let dist = (dist.square() + f64::from(DIST_EPS)).sqrt();
    let weights = (dist * -beta).softmax(2, Kind::Float);
    weights.bmm(&values.unsqueeze(2)).squeeze_dim(2)
}

/// Q(s_b, actions_b) for arbitrary actions (differentiable): `centroids` B x N x A,
/// `values` B x N, `actions` B x A; returns B.
pub fn q_at_actions(centroids: &Tensor, values: &Tensor, actions: &Tensor, beta: f64) -> Tensor {
    let diff = centroids - actions.unsqueeze(1);
    let dist = (diff
        .square()
        .sum_dim_intlist(&[-1i64][..], false, Kind::Float)
        + f64::from(DIST_EPS))
    .sqrt();
    let weights = (dist * -beta).softmax(1, Kind::Float);
    (weights * values).sum_dim_intlist(&[1i64][..], false, Kind::Float)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_exp_is_accurate() {
        let mut worst = 0f64;
        let mut x = 0.0f32;
        while x <= 126.0 {
            let want = (-f64::from(x)).exp2();
            let got = f64::from(exp2_neg(x));
            worst = worst.max((got - want).abs() / want);
            x += 0.000_37;
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp2_neg(0.0), 1.0);
        assert_eq!(exp2_neg(3.0), 0.125);
        assert_eq!(exp2_neg(126.5), 0.0);
        assert_eq!(exp2_neg(f32::INFINITY), 0.0);
        assert!(exp2_neg(f32::NAN).is_nan());
    }

    #[test]
    fn small_range_exp_is_accurate() {
        let mut worst = 0f64;
        let mut x = 0.0f32;
        while x <= 0.5 {
            let want = (-f64::from(x)).exp2();
            worst = worst.max((f64::from(exp2_neg_small(x)) - want).abs() / want);
            x += 0.000_01;
        }
        assert!(worst < 1.6e-7, "worst relative error {worst}");
        assert!(worst > 1e-8, "suspiciously exact: {worst}");
    }

    #[test]
    fn exp_without_flush_is_the_same_below_the_limit() {
        let mut x = 0.0f32;
        while x <= 126.0 {
            assert_eq!(
                exp2_neg_kernel::<false>(x).to_bits(),
                exp2_neg_kernel::<true>(x).to_bits()
            );
            x += 0.0013;
        }
    }

    #[test]
    fn argmax_takes_first_tie_and_reports_nan() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 2.0]), (1, 3.0));
        let (i, v) = argmax(&[1.0, f32::NAN, 5.0]);
        assert_eq!(i, 1);
        assert!(v.is_nan());
    }
}
