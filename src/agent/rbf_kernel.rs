//! The RBF-DQN maximum over centroids, Q(s, a_j) = sum_i w_ij v_i with
//! w_ij = softmax_i(-beta * sqrt(||a_j - a_i||^2 + 1e-7)), without the B x N x N weight tensor.
//!
//! One pass per state over the pairs i < j (the distance is symmetric): each pair's
//! exp(-beta * d_ij) is added to the numerator and denominator of both rows. Every d_ij >= d_ii
//! (the diagonal is the smallest distance), so exp(-beta * d) <= 1 and no running maximum is
//! needed: the softmax is the plain ratio and the common factor cancels. Plain f32 loops over
//! fixed-width lanes, laid out for auto-vectorisation; the fixed order makes the result
//! bitwise reproducible.

use tch::{Kind, Tensor};

/// The constant the reference adds under the square root.
pub const DIST_EPS: f32 = 1e-7;

/// Width of the accumulators of the row sums.
const LANES: usize = 8;

/// Below this exponent 2^y is flushed to zero (2^-126 is the smallest normal f32).
const EXP2_MIN: f32 = -126.0;

/// 2^y for y <= 0 (also accurate for small positive y), relative error below 3e-7; exactly 0
/// for y < -126. Split y = n + f with n = round(y), |f| <= 1/2 (exact), 2^f from its degree-6
/// Taylor polynomial in f ln 2, 2^n from the exponent bits; branch-free so that loops over it
/// vectorise.
#[inline(always)]
pub fn exp2_nonpositive(y: f32) -> f32 {
    // Adding 1.5 * 2^23 rounds to an integer that then sits in the low mantissa bits.
    const ROUNDER: f32 = 12_582_912.0;
    const LN2: f64 = std::f64::consts::LN_2;
    const C1: f32 = LN2 as f32;
    const C2: f32 = (LN2 * LN2 / 2.0) as f32;
    const C3: f32 = (LN2 * LN2 * LN2 / 6.0) as f32;
    const C4: f32 = (LN2 * LN2 * LN2 * LN2 / 24.0) as f32;
    const C5: f32 = (LN2 * LN2 * LN2 * LN2 * LN2 / 120.0) as f32;
    const C6: f32 = (LN2 * LN2 * LN2 * LN2 * LN2 * LN2 / 720.0) as f32;
    let yc = if y < EXP2_MIN { EXP2_MIN } else { y };
    let t = yc + ROUNDER;
    let n = t - ROUNDER;
    let f = yc - n;
    let p = 1.0 + f * (C1 + f * (C2 + f * (C3 + f * (C4 + f * (C5 + f * C6)))));
    let n_int = t.to_bits().wrapping_sub(ROUNDER.to_bits()) as i32;
    let scale = f32::from_bits(((n_int + 127) as u32) << 23);
    if y < EXP2_MIN {
        0.0
    } else {
        p * scale
    }
}

/// e^x through [`exp2_nonpositive`] (x log2(e) rounds once more: relative error about
/// 4e-8 |x| on top).
#[inline(always)]
pub fn exp_nonpositive(x: f32) -> f32 {
    exp2_nonpositive(x * std::f32::consts::LOG2_E)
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
    // Coordinates transposed to A rows of N, so that the loops over j read contiguous memory.
    s.coords.clear();
    s.coords.resize(a * n, 0.0);
    for (j, c) in centroids.chunks_exact(a).enumerate() {
        for (k, &x) in c.iter().enumerate() {
            s.coords[k * n + j] = x;
        }
    }
    s.num.clear();
    s.num.resize(n, 0.0);
    s.den.clear();
    s.den.resize(n, 0.0);
    s.weights.clear();
    s.weights.resize(n, 0.0);

    // exp(-beta d) = 2^(-beta log2(e) d)
    let neg_beta = -beta * std::f32::consts::LOG2_E;
    let diag = exp2_nonpositive(neg_beta * DIST_EPS.sqrt());
    for i in 0..n {
        let vi = values[i];
        // Squared distances from centroid i to every centroid j > i, summed over the
        // coordinates in order (two per pass to halve the memory traffic).
        let w = &mut s.weights[i + 1..n];
        w.fill(0.0);
        let mut k = 0;
        while k + 1 < a {
            let row0 = &s.coords[k * n + i..(k + 1) * n];
            let row1 = &s.coords[(k + 1) * n + i..(k + 2) * n];
            let (c0, c1) = (row0[0], row1[0]);
            for ((d, &x0), &x1) in w.iter_mut().zip(&row0[1..]).zip(&row1[1..]) {
                let t0 = x0 - c0;
                let t1 = x1 - c1;
                *d = *d + t0 * t0 + t1 * t1;
            }
            k += 2;
        }
        if k < a {
            let row = &s.coords[k * n + i..(k + 1) * n];
            let c = row[0];
            for (d, &x) in w.iter_mut().zip(&row[1..]) {
                let t = x - c;
                *d += t * t;
            }
        }
        // Weights; pair (i, j) contributes to row j ...
        for ((d, nj), dj) in w
            .iter_mut()
            .zip(s.num[i + 1..].iter_mut())
            .zip(s.den[i + 1..].iter_mut())
        {
            let e = exp2_nonpositive(neg_beta * (*d + DIST_EPS).sqrt());
            *d = e;
            *nj += e * vi;
            *dj += e;
        }
        // ... and to row i.
        let (rn, rd) = dot_and_sum(w, &values[i + 1..]);
        s.num[i] += diag * vi + rn;
        s.den[i] += diag + rd;
    }
    for ((o, &nj), &dj) in out.iter_mut().zip(&s.num).zip(&s.den) {
        *o = nj / dj;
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
        let mut y = -126.0f32;
        while y <= 0.5 {
            let want = f64::from(y).exp2();
            let got = f64::from(exp2_nonpositive(y));
            worst = worst.max((got - want).abs() / want);
            y += 0.000_37;
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp2_nonpositive(0.0), 1.0);
        assert_eq!(exp2_nonpositive(-3.0), 0.125);
        assert_eq!(exp2_nonpositive(-126.5), 0.0);
        assert_eq!(exp2_nonpositive(f32::NEG_INFINITY), 0.0);
        assert!(exp2_nonpositive(f32::NAN).is_nan());
        let x = -3.7f32;
        let rel = (f64::from(exp_nonpositive(x)) - f64::from(x).exp()).abs() / f64::from(x).exp();
        assert!(rel < 5e-7, "{rel}");
    }

    #[test]
    fn argmax_takes_first_tie_and_reports_nan() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 2.0]), (1, 3.0));
        let (i, v) = argmax(&[1.0, f32::NAN, 5.0]);
        assert_eq!(i, 1);
        assert!(v.is_nan());
    }
}
