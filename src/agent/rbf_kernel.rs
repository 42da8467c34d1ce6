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
//! loop over j reads contiguous memory, the action dimension a compile-time constant up to 8,
//! row sums in fixed-width lane accumulators. The order of every sum is fixed, so the result is
//! bitwise reproducible and does not depend on the vector width the compiler picks.

use tch::{Kind, Tensor};

/// The constant the reference adds under the square root.
pub const DIST_EPS: f32 = 1e-7;

/// Width of the accumulators of the row sums.
const LANES: usize = 8;

/// Above this x, 2^-x is flushed to zero (2^-126 is the smallest normal f32).
const EXP2_MAX_ARG: f32 = 126.0;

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
    // Adding 1.5 * 2^23 rounds to an integer that then sits in the low mantissa bits.
    const ROUNDER: f32 = 12_582_912.0;
    // Taylor coefficients of 2^f = e^(f ln 2) with the odd ones negated, as the polynomial is
    // evaluated at g = -f; the degree-7 remainder is below 1.2e-7 relative.
    const LN2: f64 = std::f64::consts::LN_2;
    const C1: f32 = -(LN2 as f32);
    const C2: f32 = (LN2 * LN2 / 2.0) as f32;
    const C3: f32 = -((LN2 * LN2 * LN2 / 6.0) as f32);
    const C4: f32 = (LN2 * LN2 * LN2 * LN2 / 24.0) as f32;
    const C5: f32 = -((LN2 * LN2 * LN2 * LN2 * LN2 / 120.0) as f32);
    const C6: f32 = (LN2 * LN2 * LN2 * LN2 * LN2 * LN2 / 720.0) as f32;
    let xc = if FLUSH && x > EXP2_MAX_ARG {
        EXP2_MAX_ARG
    } else {
        x
    };
    let t = ROUNDER - xc;
    let n = t - ROUNDER; // round(-x)
    let g = xc + n; // -f
                    // Estrin's scheme: a shorter dependency chain than Horner's, so iterations overlap.
    let g2 = g * g;
    let g4 = g2 * g2;
    let p = ((1.0 + C1 * g) + g2 * (C2 + C3 * g)) + g4 * ((C4 + C5 * g) + C6 * g2);
    let n_int = t.to_bits().wrapping_sub(ROUNDER.to_bits()) as i32;
    let scale = f32::from_bits(((n_int + 127) as u32) << 23);
    if FLUSH && x > EXP2_MAX_ARG {
        0.0
    } else {
        p * scale
    }
}

/// Reusable buffers for [`centroid_q_values_into`].
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    /// Centroids transposed to A rows of N.
    coords: Vec<f32>,
    weights: Vec<f32>,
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
/// `centroids` is B x N x A and `values` B x N, both row-major.
pub fn centroid_q_values(
    centroids: &[f32],
    values: &[f32],
    batch: usize,
    n: usize,
    a: usize,
    beta: f32,
) -> Vec<f32> {
    let mut out = vec![0f32; batch * n];
    let mut scratch = Scratch::default();
    centroid_q_values_into(centroids, values, batch, n, a, beta, &mut scratch, &mut out);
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
    check_shapes(centroids, values, batch, n, a);
    assert_eq!(out.len(), batch * n, "rbf kernel: output must be B x N");
    for b in 0..batch {
        state_q_values(
            &centroids[b * n * a..(b + 1) * n * a],
            &values[b * n..(b + 1) * n],
            n,
            a,
            beta,
            scratch,
            &mut out[b * n..(b + 1) * n],
        );
    }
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

fn state_q_values(
    centroids: &[f32],
    values: &[f32],
    n: usize,
    a: usize,
    beta: f32,
    s: &mut Scratch,
    out: &mut [f32],
) {
    // Scaled coordinates transposed to A rows of N.
    let kappa = beta * std::f32::consts::LOG2_E;
    s.coords.clear();
    s.coords.resize(a * n, 0.0);
    for (j, c) in centroids.chunks_exact(a).enumerate() {
        for (k, &x) in c.iter().enumerate() {
            s.coords[k * n + j] = kappa * x;
        }
    }
    s.num.clear();
    s.num.resize(n, 0.0);
    s.den.clear();
    s.den.resize(n, 0.0);
    s.weights.clear();
    s.weights.resize(n, 0.0);

    let eps = kappa * kappa * DIST_EPS;
    // When no pair is far enough for its weight to underflow, the exponential needs no
    // flush-to-zero: every scaled distance is at most 2 sqrt(A) max |x| (one unit of margin
    // covers rounding; NaN inputs give NaN either way).
    let max_abs = max_abs(&s.coords);
    let no_underflow = 2.0 * (a as f32).sqrt() * max_abs + eps.sqrt() < EXP2_MAX_ARG - 1.0;
    let rows = RowArgs {
        coords: &s.coords,
        values,
        n,
        eps,
    };
    if no_underflow {
        dispatch::<false>(&rows, a, &mut s.weights, &mut s.num, &mut s.den);
    } else {
        dispatch::<true>(&rows, a, &mut s.weights, &mut s.num, &mut s.den);
    }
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

/// One state's inputs to the pair loops.
struct RowArgs<'a> {
    /// A rows of N scaled coordinates.
    coords: &'a [f32],
    values: &'a [f32],
    n: usize,
    /// kappa^2 1e-7
    eps: f32,
}

/// Picks the loop compiled for this action dimension (1 to 8), else the general one.
fn dispatch<const FLUSH: bool>(
    r: &RowArgs,
    a: usize,
    w: &mut [f32],
    num: &mut [f32],
    den: &mut [f32],
) {
    match a {
        1 => pairs_fixed::<1, FLUSH>(r, w, num, den),
        2 => pairs_fixed::<2, FLUSH>(r, w, num, den),
        3 => pairs_fixed::<3, FLUSH>(r, w, num, den),
        4 => pairs_fixed::<4, FLUSH>(r, w, num, den),
        5 => pairs_fixed::<5, FLUSH>(r, w, num, den),
        6 => pairs_fixed::<6, FLUSH>(r, w, num, den),
        7 => pairs_fixed::<7, FLUSH>(r, w, num, den),
        8 => pairs_fixed::<8, FLUSH>(r, w, num, den),
        _ => pairs_any::<FLUSH>(r, a, w, num, den),
    }
}

/// The pair loop for a compile-time action dimension: distance, weight and row j's update in
/// one pass over j > i (the coordinate loop unrolls, the j loop vectorises), then row i's sums.
fn pairs_fixed<const A: usize, const FLUSH: bool>(
    r: &RowArgs,
    weights: &mut [f32],
    num: &mut [f32],
    den: &mut [f32],
) {
    let n = r.n;
    let diag = exp2_neg_kernel::<FLUSH>(r.eps.sqrt());
    for i in 0..n {
        let vi = r.values[i];
        let m = n - i - 1;
        let ci: [f32; A] = std::array::from_fn(|k| r.coords[k * n + i]);
        // Every slice the loop indexes has length exactly m, so no bounds check remains.
        let rows: [&[f32]; A] = std::array::from_fn(|k| &r.coords[k * n + i + 1..][..m]);
        let w = &mut weights[..m];
        let (head, tail) = num.split_at_mut(i + 1);
        let (dhead, dtail) = den.split_at_mut(i + 1);
        let (tail, dtail) = (&mut tail[..m], &mut dtail[..m]);
        for j in 0..m {
            let mut d2 = r.eps;
            for k in 0..A {
                let t = rows[k][j] - ci[k];
                d2 += t * t;
            }
            let e = exp2_neg_kernel::<FLUSH>(d2.sqrt());
            w[j] = e;
            tail[j] += e * vi;
            dtail[j] += e;
        }
        let (rn, rd) = dot_and_sum(w, &r.values[i + 1..]);
        head[i] += diag * vi + rn;
        dhead[i] += diag + rd;
    }
}

/// The pair loop for any action dimension: distances accumulated one coordinate row at a
/// time (the same summation order as [`pairs_fixed`]), then weights and updates.
fn pairs_any<const FLUSH: bool>(
    r: &RowArgs,
    a: usize,
    weights: &mut [f32],
    num: &mut [f32],
    den: &mut [f32],
) {
    let n = r.n;
    let diag = exp2_neg_kernel::<FLUSH>(r.eps.sqrt());
    for i in 0..n {
        let vi = r.values[i];
        let w = &mut weights[i + 1..n];
        w.fill(r.eps);
        for k in 0..a {
            let row = &r.coords[k * n + i..(k + 1) * n];
            let c = row[0];
            for (d, &x) in w.iter_mut().zip(&row[1..]) {
                let t = x - c;
                *d += t * t;
            }
        }
        let (head, tail) = num.split_at_mut(i + 1);
        let (dhead, dtail) = den.split_at_mut(i + 1);
        for ((d, nj), dj) in w.iter_mut().zip(tail.iter_mut()).zip(dtail.iter_mut()) {
            let e = exp2_neg_kernel::<FLUSH>(d.sqrt());
            *d = e;
            *nj += e * vi;
            *dj += e;
        }
        let (rn, rd) = dot_and_sum(w, &r.values[i + 1..]);
        head[i] += diag * vi + rn;
        dhead[i] += diag + rd;
    }
}

/// (sum w_j v_j, sum w_j) over lane accumulators, in a fixed order.
#[inline(always)]
fn dot_and_sum(w: &[f32], v: &[f32]) -> (f32, f32) {
    let mut acc_n = [0f32; LANES];
    let mut acc_d = [0f32; LANES];
    let wc = w.chunks_exact(LANES);
    let vc = v.chunks_exact(LANES);
    let (wr, vr) = (wc.remainder(), vc.remainder());
    for (cw, cv) in wc.zip(vc) {
        for l in 0..LANES {
            acc_n[l] += cw[l] * cv[l];
            acc_d[l] += cw[l];
        }
    }
    let mut num = 0f32;
    let mut den = 0f32;
    for l in 0..LANES {
        num += acc_n[l];
        den += acc_d[l];
    }
    for (&x, &y) in wr.iter().zip(vr) {
        num += x * y;
        den += x;
    }
    (num, den)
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
