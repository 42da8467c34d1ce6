//! The level rows, the greedy descent over the levels and the Q-values of chosen bins, as
//! loops over reused buffers with the roundings of the LibTorch operations they replaced (the
//! tests keep those operations as the reference).

use super::network::C2fNet;
use super::passes::{self, Workspace};
use crate::agent::nn::layers::reused;
use crate::agent::simd;
use tch::Tensor;

/// The level rows' layout: inputs x [B, X] ++ interval centres [B, D] ++ onehot(level) [L].
#[derive(Debug, Clone, Copy)]
pub(super) struct Levels {
    pub levels: usize,
    pub bins: usize,
    pub action_dim: usize,
}

/// What one greedy descent found for B inputs, each level-major [L, B, D].
#[derive(Debug)]
pub(super) struct Descent {
    /// The chosen bins.
    pub idx: Vec<usize>,
    /// The centres of the intervals each level chose from.
    pub centres: Vec<f32>,
    /// The Q-values of the chosen bins.
    pub q: Vec<f32>,
}

/// The first greatest of `values` and its index; a NaN wins where it first appears
/// (LibTorch's `max_dim`).
fn first_max(values: &[f32]) -> (usize, f32) {
    let (mut at, mut best) = (0, values[0]);
    for (k, &v) in values.iter().enumerate() {
        if v > best || v.is_nan() {
            (at, best) = (k, v);
            if v.is_nan() {
                break;
            }
        }
    }
    (at, best)
}

impl Levels {
    /// Rows [count B, X + D + L] of levels `first..first + count` for inputs `x` [B, X] at the
    /// centres `centres` [count, B, D], written into the buffer `slot` (reused while its shape
    /// holds).
    pub fn rows(
        &self,
        x: &Tensor,
        centres: &[f32],
        first: usize,
        slot: &mut Option<Tensor>,
    ) -> Tensor {
        let (l, d) = (self.levels, self.action_dim);
        let size = x.size();
        let (b, xw) = (size[0] as usize, size[1] as usize);
        let count = centres.len() / (b * d).max(1);
        assert_eq!(centres.len(), count * b * d, "cqn rows: centres per row");
        assert!(first + count <= l, "cqn rows: levels past the last");
        let width = xw + d + l;
        let rows = reused(slot, &[(count * b) as i64, width as i64]);
        simd::with_f32(&[x], &[&rows], |r, w| {
            let x = r[0];
            for (at, row) in w[0].chunks_exact_mut(width).enumerate() {
                let (level, i) = (first + at / b, at % b);
                row[..xw].copy_from_slice(&x[i * xw..(i + 1) * xw]);
                row[xw..xw + d].copy_from_slice(&centres[at * d..(at + 1) * d]);
                for (k, v) in row[xw + d..].iter_mut().enumerate() {
                    *v = if k == level { 1.0 } else { 0.0 };
                }
            }
        });
        rows
    }

    /// Level by level, the best bin of every dimension under `net` for inputs `x` [B, X], the
    /// rows in `slot` and the passes through `ws`.
    pub fn descend(
        &self,
        net: &C2fNet,
        x: &Tensor,
        slot: &mut Option<Tensor>,
        ws: &mut Workspace,
    ) -> Descent {
        let (b, d, k) = (x.size()[0] as usize, self.action_dim, self.bins);
        let mut low = vec![-1.0f32; b * d];
        let mut high = vec![1.0f32; b * d];
        let total = self.levels * b * d;
        let mut out = Descent {
            idx: Vec::with_capacity(total),
            centres: Vec::with_capacity(total),
            q: Vec::with_capacity(total),
        };
        for level in 0..self.levels {
            let start = out.centres.len();
            let centres = low.iter().zip(&high).map(|(&lo, &hi)| (lo + hi) / 2.0);
            out.centres.extend(centres);
            let rows = self.rows(x, &out.centres[start..], level, slot);
            let q = passes::forward(net, &rows, ws, false);
            simd::with_f32(&[&q], &[], |r, _| {
                assert_eq!(
                    r[0].len(),
                    b * d * k,
                    "cqn descend: Q per row, dimension and bin"
                );
                for (at, values) in r[0].chunks_exact(k).enumerate() {
                    let (bin, best) = first_max(values);
                    out.idx.push(bin);
                    out.q.push(best);
                    let slice = (high[at] - low[at]) / k as f32;
                    let from = low[at] + slice * bin as f32;
                    low[at] = if from < -1.0 { -1.0 } else { from };
                    let to = from + slice;
                    high[at] = if to > 1.0 { 1.0 } else { to };
                }
            });
        }
        out
    }

    /// Q-values [L, B, D] of `net` at the bins `idx` [L, B, D] of the levels' rows for inputs
    /// `x` at `centres` [L, B, D], the rows in `slot` and the pass through `ws`.
    pub fn chosen_q(
        &self,
        net: &C2fNet,
        x: &Tensor,
        (centres, idx): (&[f32], &[usize]),
        slot: &mut Option<Tensor>,
        ws: &mut Workspace,
    ) -> Vec<f32> {
        let rows = self.rows(x, centres, 0, slot);
        let q = passes::forward(net, &rows, ws, false);
        self.pick(&q, idx)
    }

    /// The entries of `q` [rows, D, bins] at `idx` [rows D].
    pub fn pick(&self, q: &Tensor, idx: &[usize]) -> Vec<f32> {
        let k = self.bins;
        simd::with_f32(&[q], &[], |r, _| {
            let q = r[0];
            assert_eq!(
                q.len(),
                idx.len() * k,
                "cqn pick: one bin per row and dimension"
            );
            idx.iter()
                .enumerate()
                .map(|(at, &i)| {
                    assert!(i < k, "cqn pick: bin {i} of {k}");
                    q[at * k + i]
                })
                .collect()
        })
    }

    /// `values` [rows D] scattered into `slot` [rows, D, bins] at `idx`, zero elsewhere.
    pub fn scatter(&self, values: &[f32], idx: &[usize], slot: &mut Option<Tensor>) -> Tensor {
        let (k, d) = (self.bins, self.action_dim);
        assert_eq!(values.len(), idx.len(), "cqn scatter: one value per index");
        let out = reused(slot, &[(idx.len() / d) as i64, d as i64, k as i64]);
        simd::with_f32_mut(&[&out], |w| {
            w[0].fill(0.0);
            for (at, (&i, &v)) in idx.iter().zip(values).enumerate() {
                assert!(i < k, "cqn scatter: bin {i} of {k}");
                w[0][at * k + i] = v;
            }
        });
        out
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::agent::cqn::config::{CqnConfig, Preset};
    use crate::agent::nn::nets::to_vec;
    use crate::rng::stream;
    use rand::Rng as _;
    use tch::Kind;

    /// The LibTorch operations this module replaced: x ++ prev ++ onehot(level).
    pub(in crate::agent::cqn) fn reference_input(
        levels: usize,
        x: &Tensor,
        prev: &Tensor,
        level: usize,
    ) -> Tensor {
        let n = x.size()[0];
        let onehot = Tensor::eye(levels as i64, tch::kind::FLOAT_CPU)
            .get(level as i64)
            .unsqueeze(0)
            .expand(&[n, levels as i64], false);
        Tensor::cat(&[x, prev, &onehot], 1)
    }

    /// The replaced descent: (idx [L, B, D] as f32, centres, q).
    pub(in crate::agent::cqn) fn reference_descend(
        lv: Levels,
        net: &C2fNet,
        x: &Tensor,
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let _guard = tch::no_grad_guard();
        let (n, d) = (x.size()[0], lv.action_dim as i64);
        let mut low = Tensor::full(&[n, d], -1.0, tch::kind::FLOAT_CPU);
        let mut high = Tensor::full(&[n, d], 1.0, tch::kind::FLOAT_CPU);
        let (mut idxs, mut prevs, mut qs) = (Vec::new(), Vec::new(), Vec::new());
        let mut ws = Workspace::default();
        for level in 0..lv.levels {
            let prev = (&low + &high) / 2.0;
            let input = reference_input(lv.levels, x, &prev, level);
            let q = passes::forward(net, &input, &mut ws, false);
            let (qmax, idx) = q.max_dim(-1, false);
            let slice = (&high - &low) / lv.bins as f64;
            let start = &low + &slice * idx.to_kind(Kind::Float);
            low = start.clamp_min(-1.0);
            high = (start + slice).clamp_max(1.0);
            idxs.push(idx);
            prevs.push(prev);
            qs.push(qmax);
        }
        let flat = |t: Vec<Tensor>| to_vec(&Tensor::stack(&t, 0).to_kind(Kind::Float));
        (flat(idxs), flat(prevs), flat(qs))
    }

    fn net(preset: Preset, levels: usize, bins: usize, x: usize, d: usize, seed: u64) -> C2fNet {
        let cfg = CqnConfig {
            levels,
            bins,
            hidden: vec![16, 12],
            dueling: seed % 2 == 1,
            ..CqnConfig::preset(preset)
        };
        let net = C2fNet::new(x + d + levels, d, &cfg, &mut stream(seed, "test/cqn", 0));
        if seed > 0 {
            // Off the zero-initialised heads, so that bins differ (seed 0 keeps the ties).
            let mut rng = stream(seed, "test/perturb", 0);
            tch::no_grad(|| {
                for mut p in net.parameters() {
                    let noise: Vec<f32> = (0..p.numel())
                        .map(|_| rng.gen_range(-0.5f32..0.5))
                        .collect();
                    let _ = p.g_add_(&Tensor::of_slice(&noise).reshape(&p.size()));
                }
            });
        }
        net
    }

    fn inputs(seed: u64, b: usize, x: usize) -> Tensor {
        let mut rng = stream(seed, "test/inputs", 0);
        let v: Vec<f32> = (0..b * x).map(|_| rng.gen_range(-2.0f32..2.0)).collect();
        Tensor::of_slice(&v).reshape(&[b as i64, x as i64])
    }

    #[test]
    fn the_descent_gives_the_replaced_operations_bits() {
        let cases = [
            (Preset::Cqn, 3, 5, 0),
            (Preset::Cqn, 3, 5, 1),
            (Preset::Cqn, 2, 3, 2),
            (Preset::Decqn, 1, 2, 3),
            (Preset::Decqn, 1, 2, 0),
            (Preset::Cqn, 4, 2, 4),
        ];
        for (case, (preset, levels, bins, seed)) in cases.into_iter().enumerate() {
            // One row, as greedy_action has, in one case.
            let (xw, d, b) = (7, 3, if case == 2 { 1 } else { 9 });
            let lv = Levels {
                levels,
                bins,
                action_dim: d,
            };
            let net = net(preset, levels, bins, xw, d, seed);
            let x = inputs(seed, b, xw);
            let got = lv.descend(&net, &x, &mut None, &mut Workspace::default());
            let (idx, centres, q) = reference_descend(lv, &net, &x);
            let got_idx: Vec<f32> = got.idx.iter().map(|&i| i as f32).collect();
            assert_eq!(got_idx, idx, "bins, case {seed}");
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got.centres), bits(&centres), "centres, case {seed}");
            assert_eq!(bits(&got.q), bits(&q), "q, case {seed}");
            if seed == 0 {
                assert!(got.idx.iter().all(|&i| i == 0), "ties go to the first bin");
            } else {
                assert!(
                    got.idx.iter().any(|&i| i > 0),
                    "a case that moves off bin 0"
                );
            }
            // The chosen Q-values at every level's rows, against cat + gather.
            let mut slot = None;
            let chosen = lv.chosen_q(
                &net,
                &x,
                (&got.centres, &got.idx),
                &mut slot,
                &mut Workspace::default(),
            );
            let prev = Tensor::of_slice(&got.centres).reshape(&[levels as i64, b as i64, d as i64]);
            let rows: Vec<Tensor> = (0..levels)
                .map(|l| reference_input(levels, &x, &prev.get(l as i64), l))
                .collect();
            let q_all = passes::forward(
                &net,
                &Tensor::cat(&rows, 0),
                &mut Workspace::default(),
                false,
            );
            let picked = Tensor::of_slice(&got.idx.iter().map(|&i| i as i64).collect::<Vec<_>>())
                .reshape(&[levels as i64 * b as i64, d as i64, 1]);
            let want = to_vec(&q_all.gather(-1, &picked, false));
            assert_eq!(bits(&chosen), bits(&want), "chosen q, case {seed}");
        }
    }

    #[test]
    fn first_max_is_max_dim_on_rows_with_nan_infinities_and_signed_zeros() {
        let mut rng = stream(0, "test/first_max", 0);
        let specials = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, 1.0];
        for k in [2, 3, 5, 16, 33] {
            let rows = 200;
            let v: Vec<f32> = (0..rows * k)
                .map(|_| match rng.gen_range(0..4) {
                    0 => specials[rng.gen_range(0..specials.len())],
                    _ => rng.gen_range(-2i32..3) as f32,
                })
                .collect();
            let (best, idx) = Tensor::of_slice(&v)
                .reshape(&[rows as i64, k as i64])
                .max_dim(-1, false);
            let (best, idx) = (to_vec(&best), Vec::<i64>::from(&idx));
            for (r, values) in v.chunks_exact(k).enumerate() {
                let (at, got) = first_max(values);
                assert_eq!(at as i64, idx[r], "k {k}, row {values:?}");
                assert_eq!(got.to_bits(), best[r].to_bits(), "k {k}, row {values:?}");
            }
        }
    }

    #[test]
    fn a_nan_wins_where_it_first_appears_and_ties_go_first() {
        assert_eq!(first_max(&[1.0, 3.0, 3.0, 2.0]), (1, 3.0));
        let (at, v) = first_max(&[1.0, f32::NAN, 5.0, f32::NAN]);
        assert!(at == 1 && v.is_nan());
        let t = Tensor::of_slice(&[1.0f32, f32::NAN, 5.0, f32::NAN, 2.0, 2.0]).reshape(&[2, 3]);
        let (_, idx) = t.max_dim(-1, false);
        assert_eq!(Vec::<i64>::from(&idx), vec![1, 0], "LibTorch agrees");
    }

    #[test]
    fn the_scatter_writes_each_value_at_its_bin_and_zero_elsewhere() {
        let lv = Levels {
            levels: 2,
            bins: 3,
            action_dim: 2,
        };
        let idx = [2, 0, 1, 1];
        let values = [1.5f32, -2.0, 0.25, 4.0];
        let mut slot = None;
        let first = lv.scatter(&values, &idx, &mut slot);
        let want = Tensor::zeros(&[2, 2, 3], tch::kind::FLOAT_CPU).scatter(
            -1,
            &Tensor::of_slice(&[2i64, 0, 1, 1]).reshape(&[2, 2, 1]),
            &Tensor::of_slice(&values).reshape(&[2, 2, 1]),
        );
        let bits = |t: &Tensor| to_vec(t).iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&first), bits(&want));
        // A second scatter into the reused buffer leaves nothing of the first.
        let again = lv.scatter(&[9.0f32; 4], &[0, 1, 2, 0], &mut slot);
        assert_eq!(
            to_vec(&again),
            vec![9.0, 0.0, 0.0, 0.0, 9.0, 0.0, 0.0, 0.0, 9.0, 9.0, 0.0, 0.0]
        );
    }
}
