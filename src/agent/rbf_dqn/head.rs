//! RBF-DQN's head as plain f32 loops over batch rows: the values (dueling or not) and
//! centroids from the networks' outputs, Q(s, a) = sum_i softmax_i(-beta d_i) v_i with
//! d_i = sqrt(||c_i - a||^2 + 1e-7), the TD loss, and in the same pass its gradients with
//! respect to the raw value output and the location output before its tanh.
//!
//! The gradients: dL/dq_b = w_b l'(e_b) / B (l' = 2e squared, clamp(e, -delta, delta) Huber),
//! dL/dv_i = dq p_i (p the softmax), dL/dc_i = dq p_i (v_i - q) (-beta / d_i) (c_i - a), times
//! the bound for c = bound tanh(u), times 1 - tanh^2; dueling: the state gets sum_i dv_i and
//! advantage i gets dv_i - mean(dv).

use crate::agent::nn::rbf_kernel::DIST_EPS;

/// The head's sizes and constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadShape {
    pub num_centroids: usize,
    pub action_dim: usize,
    pub beta: f32,
    /// Centroids are `action_bound * tanh(location output)`.
    pub action_bound: f32,
    /// The value output is [state, advantages] (N + 1 per row).
    pub dueling: bool,
}

impl HeadShape {
    /// Entries of the value network's output per row.
    pub fn value_outputs(&self) -> usize {
        self.num_centroids + usize::from(self.dueling)
    }

    /// Entries of the location network's output per row (N x A).
    pub fn location_outputs(&self) -> usize {
        self.num_centroids * self.action_dim
    }
}

/// The TD loss of the head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeadLoss {
    Squared,
    Huber { delta: f32 },
}

/// One batch for [`loss_and_grads`]: `value_out` B x N(+1), `unit` the tanh of the location
/// output B x N.A, `actions` B x A, targets `y` B, optional IS `weights` B.
#[derive(Debug, Clone, Copy)]
pub struct HeadBatch<'a> {
    pub value_out: &'a [f32],
    pub unit: &'a [f32],
    pub actions: &'a [f32],
    pub y: &'a [f32],
    pub weights: Option<&'a [f32]>,
}

/// Where [`loss_and_grads`] writes: Q(s, a) - y per row (B), dL/d value_out (B x N(+1)) and
/// dL/d location output before the tanh (B x N.A).
#[derive(Debug)]
pub struct HeadGrads<'a> {
    pub error: &'a mut [f32],
    pub d_value_out: &'a mut [f32],
    pub d_location_out: &'a mut [f32],
}

/// Per-row buffers, reused from call to call.
#[derive(Debug, Default, Clone)]
pub struct RowScratch {
    values: Vec<f32>,
    dist: Vec<f32>,
    weights: Vec<f32>,
}

impl RowScratch {
    fn fit(&mut self, n: usize) {
        for v in [&mut self.values, &mut self.dist, &mut self.weights] {
            v.resize(n, 0.0);
        }
    }
}

/// The values of one row from its value output: the output itself, or dueling
/// (state + advantage_i) - mean(advantages).
pub fn row_values(shape: &HeadShape, out: &[f32], values: &mut [f32]) {
    let n = shape.num_centroids;
    if shape.dueling {
        let (state, adv) = (out[0], &out[1..=n]);
        let mean = adv.iter().sum::<f32>() / n as f32;
        for (v, &x) in values.iter_mut().zip(adv) {
            *v = (state + x) - mean;
        }
    } else {
        values.copy_from_slice(&out[..n]);
    }
}

/// Values (B x N) for a batch of value outputs (B x N(+1)).
pub fn batch_values(shape: &HeadShape, value_out: &[f32], values: &mut Vec<f32>) {
    let (n, width) = (shape.num_centroids, shape.value_outputs());
    assert_eq!(value_out.len() % width, 0, "rbf head: value output rows");
    values.resize(value_out.len() / width * n, 0.0);
    for (out, v) in value_out
        .chunks_exact(width)
        .zip(values.chunks_exact_mut(n))
    {
        row_values(shape, out, v);
    }
}

/// Centroids `action_bound * unit` (in place when the bound is not 1).
pub fn scale_centroids(shape: &HeadShape, unit: &mut [f32]) {
    if shape.action_bound != 1.0 {
        for u in unit {
            *u *= shape.action_bound;
        }
    }
}

/// Distances d_i from `action` to the centroids `bound * unit` of one row and the softmax of
/// -beta d (max subtracted); returns Q = sum_i p_i v_i. The element-wise loops vectorise and
/// the maximum runs in lanes (a maximum ignoring NaN does not depend on the order); every sum
/// keeps its order (a centroid's squared distance in dimension order, the softmax's total and
/// Q in centroid order).
fn row_q(
    shape: &HeadShape,
    unit: &[f32],
    action: &[f32],
    values: &[f32],
    dist: &mut [f32],
    p: &mut [f32],
) -> f32 {
    let bound = shape.action_bound;
    match shape.action_dim {
        1 => squared_distances::<1>(bound, unit, action, dist),
        2 => squared_distances::<2>(bound, unit, action, dist),
        3 => squared_distances::<3>(bound, unit, action, dist),
        4 => squared_distances::<4>(bound, unit, action, dist),
        5 => squared_distances::<5>(bound, unit, action, dist),
        6 => squared_distances::<6>(bound, unit, action, dist),
        7 => squared_distances::<7>(bound, unit, action, dist),
        8 => squared_distances::<8>(bound, unit, action, dist),
        _ => squared_distances::<0>(bound, unit, action, dist),
    }
    let beta = shape.beta;
    for (d, z) in dist.iter_mut().zip(p.iter_mut()) {
        *d = (*d + DIST_EPS).sqrt();
        *z = -beta * *d;
    }
    let top = max_ignoring_nan(p);
    // The total's additions wait on nothing but the exponentials, which are independent.
    let mut total = 0f32;
    for z in p.iter_mut() {
        *z = (*z - top).exp();
        total += *z;
    }
    for z in p.iter_mut() {
        *z /= total;
    }
    p.iter().zip(values).fold(0f32, |q, (&z, &v)| q + z * v)
}

/// The largest entry (NaN entries ignored; -inf for none), in 8 lanes: what `f32::max` folded
/// from -inf gives, unless +0 and -0 are both present (never here: every -beta d has the sign
/// of -beta).
fn max_ignoring_nan(x: &[f32]) -> f32 {
    let mut lanes = [f32::NEG_INFINITY; 8];
    let chunks = x.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for (l, &v) in lanes.iter_mut().zip(c) {
            *l = l.max(v);
        }
    }
    let top = tail.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
    lanes.iter().fold(top, |m, &v| m.max(v))
}

/// sq_i = sum_k (bound u_ik - x_k)^2 per centroid i (A columns of `unit`; `A` 0: the action's
/// length at run time), summed in k order from 0, written to `sq`.
#[inline(always)]
fn squared_distances<const A: usize>(bound: f32, unit: &[f32], action: &[f32], sq: &mut [f32]) {
    let a = if A > 0 { A } else { action.len() };
    if a == 0 {
        sq.fill(0.0);
        return;
    }
    let x = &action[..a];
    for (s, c) in sq.iter_mut().zip(unit.chunks_exact(a)) {
        let mut sum = 0f32;
        for (&u, &xk) in c.iter().zip(x) {
            let diff = bound * u - xk;
            sum += diff * diff;
        }
        *s = sum;
    }
}

/// Q(s_b, a_b) for every row: `values` B x N, `unit` B x N.A (centroids / bound), `actions`
/// B x A, written to `q` (B).
pub fn q_at_actions(
    shape: &HeadShape,
    values: &[f32],
    unit: &[f32],
    actions: &[f32],
    scratch: &mut RowScratch,
    q: &mut [f32],
) {
    let (n, a) = (shape.num_centroids, shape.action_dim);
    let rows = q.len();
    assert!(
        values.len() == rows * n && unit.len() == rows * n * a && actions.len() == rows * a,
        "rbf head: shapes"
    );
    scratch.fit(n);
    for (b, qb) in q.iter_mut().enumerate() {
        *qb = row_q(
            shape,
            &unit[b * n * a..][..n * a],
            &actions[b * a..][..a],
            &values[b * n..][..n],
            &mut scratch.dist,
            &mut scratch.weights,
        );
    }
}

/// The loss (IS-weighted mean over rows) and its gradients, one pass per row; see the module
/// documentation for the formulas.
pub fn loss_and_grads(
    shape: &HeadShape,
    loss: HeadLoss,
    batch: &HeadBatch,
    scratch: &mut RowScratch,
    out: &mut HeadGrads,
) -> f64 {
    let (n, a) = (shape.num_centroids, shape.action_dim);
    let (nv, nl) = (shape.value_outputs(), shape.location_outputs());
    let rows = batch.y.len();
    assert!(
        batch.value_out.len() == rows * nv
            && batch.unit.len() == rows * nl
            && batch.actions.len() == rows * a
            && batch.weights.is_none_or(|w| w.len() == rows)
            && out.error.len() == rows
            && out.d_value_out.len() == rows * nv
            && out.d_location_out.len() == rows * nl,
        "rbf head: shapes"
    );
    scratch.fit(n);
    let RowScratch {
        values,
        dist,
        weights: p,
    } = scratch;
    let inv_rows = 1.0 / rows as f32;
    let mut total = 0f64;
    for b in 0..rows {
        let unit = &batch.unit[b * nl..][..nl];
        let action = &batch.actions[b * a..][..a];
        row_values(shape, &batch.value_out[b * nv..][..nv], values);
        let q = row_q(shape, unit, action, values, dist, p);
        let e = q - batch.y[b];
        out.error[b] = e;
        let (per_row, d_error) = match loss {
            HeadLoss::Squared => (e * e, e * 2.0),
            HeadLoss::Huber { delta } => {
                let abs = e.abs();
                let quad = abs.min(delta);
                (
                    quad * quad * 0.5 + (abs - quad) * delta,
                    e.clamp(-delta, delta),
                )
            }
        };
        let wt = batch.weights.map_or(1.0, |w| w[b]);
        total += f64::from(per_row * wt);
        let dq = d_error * inv_rows * wt;
        let dv_out = &mut out.d_value_out[b * nv..][..nv];
        let dl_out = &mut out.d_location_out[b * nl..][..nl];
        let dv = if shape.dueling {
            &mut dv_out[1..]
        } else {
            &mut dv_out[..]
        };
        for i in 0..n {
            dv[i] = p[i] * dq;
            let coef = dv[i] * (values[i] - q) * -shape.beta / dist[i];
            let (c, g) = (&unit[i * a..][..a], &mut dl_out[i * a..][..a]);
            for ((g, &u), &x) in g.iter_mut().zip(c).zip(action) {
                let dc = (shape.action_bound * u - x) * coef * shape.action_bound;
                *g = dc * (1.0 - u * u);
            }
        }
        if shape.dueling {
            let sum: f32 = dv.iter().sum();
            let mean = sum / n as f32;
            for g in dv.iter_mut() {
                *g -= mean;
            }
            dv_out[0] = sum;
        }
    }
    total / rows as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;
    use rand::Rng as _;

    /// The row pass as it was before its loops were laid out to vectorise (d471a23): one
    /// running maximum beside the roots, distances one dimension at a time for all centroids.
    fn reference_row_q(
        shape: &HeadShape,
        unit: &[f32],
        action: &[f32],
        values: &[f32],
        dist: &mut [f32],
        p: &mut [f32],
    ) -> f32 {
        let a = action.len();
        dist.fill(0.0);
        for (k, &x) in action.iter().enumerate() {
            for (s, c) in dist.iter_mut().zip(unit.chunks_exact(a)) {
                let diff = shape.action_bound * c[k] - x;
                *s += diff * diff;
            }
        }
        let mut top = f32::NEG_INFINITY;
        for (d, z) in dist.iter_mut().zip(p.iter_mut()) {
            *d = (*d + DIST_EPS).sqrt();
            *z = -shape.beta * *d;
            top = top.max(*z);
        }
        for z in p.iter_mut() {
            *z = (*z - top).exp();
        }
        let total = p.iter().fold(0f32, |t, &z| t + z);
        for z in p.iter_mut() {
            *z /= total;
        }
        p.iter().zip(values).fold(0f32, |q, (&z, &v)| q + z * v)
    }

    fn bits(x: &[f32]) -> Vec<u32> {
        x.iter().map(|v| v.to_bits()).collect()
    }

    /// Q, the distances and the softmax weights, bit for bit, over action sizes 1-9 (9: the
    /// size known only at run time), 1-100 centroids, both bounds, beta positive, 0 and
    /// negative, and rows holding NaN and infinite coordinates or a NaN action.
    #[test]
    fn row_pass_has_the_bits_of_the_reference_loops() {
        let mut rng = stream(5, "rbf-head-bits", 0);
        let mut checked = 0;
        for a in 1..=9usize {
            for n in [1usize, 3, 8, 9, 17, 100] {
                for case in 0..8 {
                    let shape = HeadShape {
                        num_centroids: n,
                        action_dim: a,
                        beta: [1.0, 0.3, 7.5, 0.0, -1.0, 2.0, 1.0, -1.0][case],
                        action_bound: if case % 2 == 0 { 1.0 } else { 0.7 },
                        dueling: false,
                    };
                    let mut unit: Vec<f32> = (0..n * a).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    let mut action: Vec<f32> = (0..a).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    if case == 6 {
                        action[rng.gen_range(0..a)] = f32::NAN;
                    }
                    let values: Vec<f32> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
                    if case == 4 {
                        unit[rng.gen_range(0..n * a)] = f32::NAN;
                    }
                    if case == 5 {
                        unit[rng.gen_range(0..n * a)] = f32::INFINITY;
                    }
                    let (mut d0, mut p0) = (vec![0f32; n], vec![0f32; n]);
                    let (mut d1, mut p1) = (vec![7f32; n], vec![7f32; n]);
                    let want = reference_row_q(&shape, &unit, &action, &values, &mut d0, &mut p0);
                    let got = row_q(&shape, &unit, &action, &values, &mut d1, &mut p1);
                    let label = format!("A {a}, N {n}, case {case}");
                    assert_eq!(got.to_bits(), want.to_bits(), "{label}: Q");
                    assert_eq!(bits(&d1), bits(&d0), "{label}: distances");
                    assert_eq!(bits(&p1), bits(&p0), "{label}: weights");
                    checked += usize::from(want.is_finite());
                }
            }
        }
        assert!(checked > 200, "finite rows checked: {checked}");
    }

    #[test]
    fn lane_maximum_is_the_folded_maximum() {
        let mut rng = stream(6, "rbf-head-max", 0);
        for len in 0..40usize {
            let mut x: Vec<f32> = (0..len).map(|_| rng.gen_range(-5.0..5.0)).collect();
            for v in x.iter_mut().step_by(3) {
                if rng.gen_bool(0.3) {
                    *v = f32::NAN;
                }
            }
            let want = x.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
            assert_eq!(max_ignoring_nan(&x).to_bits(), want.to_bits(), "len {len}");
        }
        assert_eq!(max_ignoring_nan(&[f32::NAN; 9]), f32::NEG_INFINITY);
    }
}
