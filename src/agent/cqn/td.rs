//! The TD targets, the loss of each TD error and the loss's gradient by Q-value, as loops with
//! the roundings of the LibTorch operations they replaced (the tests keep those operations as
//! the reference). The means over levels, dimensions and the batch stay LibTorch's.

use super::config::Loss;

/// The transition of entry `e` of a level-major [L, B, per] layout.
fn transition(e: usize, b: usize, per: usize) -> usize {
    (e / per) % b
}

/// y = r + (1 - done) disc q_next, for `q_next` [L, B, per] (per: 1 or D entries a
/// transition and level).
pub(super) fn targets(
    (reward, done, disc): (&[f32], &[f32], &[f32]),
    q_next: &[f32],
    per: usize,
) -> Vec<f32> {
    let b = reward.len();
    let keep: Vec<f32> = done
        .iter()
        .zip(disc)
        .map(|(&d, &g)| (1.0 - d) * g)
        .collect();
    q_next
        .iter()
        .enumerate()
        .map(|(e, &q)| {
            let i = transition(e, b, per);
            reward[i] + keep[i] * q
        })
        .collect()
}

/// The loss of each TD error and its derivative.
pub(super) fn loss_and_slope(loss: Loss, delta: f32, err: &[f32]) -> (Vec<f32>, Vec<f32>) {
    match loss {
        Loss::Mse => (
            err.iter().map(|&e| e * e).collect(),
            err.iter().map(|&e| e * 2.0).collect(),
        ),
        Loss::Huber => {
            let value = err
                .iter()
                .map(|&e| {
                    let a = e.abs();
                    let small = if a > delta { delta } else { a };
                    small * small * 0.5 + (a - small) * delta
                })
                .collect();
            (value, err.iter().map(|&e| e.clamp(-delta, delta)).collect())
        }
    }
}

/// d loss / d Q [L, B, D] from the slopes [L, B, per]: slope w_i / terms, then, for one entry
/// a transition and level (the mean over D), divided by D for each of the D Q-values.
pub(super) fn gradient(
    slope: &[f32],
    (weights, terms): (Option<&[f32]>, usize),
    (b, per, d): (usize, usize, usize),
) -> Vec<f32> {
    let unweighted = (1.0 / terms as f64) as f32;
    let scale: Vec<f32> = match weights {
        Some(w) => w.iter().map(|&w| w / terms as f32).collect(),
        None => vec![unweighted; b],
    };
    let d_err = slope
        .iter()
        .enumerate()
        .map(|(e, &s)| s * scale[transition(e, b, per)]);
    if per == d {
        d_err.collect()
    } else {
        d_err
            .flat_map(|g| std::iter::repeat_n(g / d as f32, d))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::nn::nets::to_vec;
    use crate::rng::stream;
    use rand::Rng as _;
    use tch::Tensor;

    fn draw(seed: u64, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        let mut rng = stream(seed, "test/td", 0);
        (0..n).map(|_| rng.gen_range(lo..hi)).collect()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }

    /// The replaced operations, on tensors shaped [L, B, per] (per > 1) or [L, B].
    fn reference(
        (l, b, per, d): (usize, usize, usize, usize),
        [reward, done, disc, q_next, q]: [&[f32]; 5],
        (loss, delta, weights): (Loss, f64, Option<&[f32]>),
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let shape: Vec<i64> = if per > 1 {
            vec![l as i64, b as i64, per as i64]
        } else {
            vec![l as i64, b as i64]
        };
        let by_transition: Vec<i64> = if per > 1 { vec![1, -1, 1] } else { vec![1, -1] };
        let t = |v: &[f32]| Tensor::of_slice(v);
        let keep: Tensor = (1.0 - t(done)) * t(disc);
        let y = t(reward).reshape(&by_transition)
            + keep.reshape(&by_transition) * t(q_next).reshape(&shape);
        let err = t(q).reshape(&shape) - &y;
        let (value, slope) = match loss {
            Loss::Mse => (err.square(), &err * 2.0),
            Loss::Huber => {
                let a = err.abs();
                let small = a.clamp_max(delta);
                let value = &small * &small * 0.5 + (a - &small) * delta;
                (value, err.clamp(-delta, delta))
            }
        };
        let terms = (if per > 1 { l * d } else { l } * b) as f64;
        let scale = match weights {
            Some(w) => t(w) / terms,
            None => Tensor::full(&[b as i64], 1.0 / terms, tch::kind::FLOAT_CPU),
        };
        let d_err = slope * scale.reshape(&by_transition);
        let d_q = if per > 1 {
            d_err
        } else {
            (d_err / d as f64)
                .unsqueeze(-1)
                .expand(&[l as i64, b as i64, d as i64], false)
        };
        (to_vec(&y), to_vec(&err), to_vec(&value), to_vec(&d_q))
    }

    #[test]
    fn targets_losses_and_gradients_give_the_replaced_operations_bits() {
        for (case, (l, b, d, mean, loss, weighted)) in [
            (3, 9, 4, false, Loss::Mse, false),
            (3, 9, 4, false, Loss::Huber, true),
            (1, 11, 5, true, Loss::Huber, false),
            (1, 11, 5, true, Loss::Mse, true),
            (2, 7, 3, true, Loss::Huber, true),
            (1, 6, 1, true, Loss::Huber, true),
        ]
        .into_iter()
        .enumerate()
        {
            let seed = case as u64;
            let per = if mean { 1 } else { d };
            let reward = draw(seed, b, -1.0, 1.0);
            let done: Vec<f32> = draw(seed + 10, b, 0.0, 1.0)
                .iter()
                .map(|&u| if u < 0.3 { 1.0 } else { 0.0 })
                .collect();
            let disc = draw(seed + 20, b, 0.5, 1.0);
            let q_next = draw(seed + 30, l * b * per, -3.0, 3.0);
            let q = draw(seed + 40, l * b * per, -3.0, 3.0);
            let weights = weighted.then(|| draw(seed + 50, b, 0.1, 2.0));
            let delta = 0.7f64;
            let (y_ref, err_ref, value_ref, d_q_ref) = reference(
                (l, b, per, d),
                [&reward, &done, &disc, &q_next, &q],
                (loss, delta, weights.as_deref()),
            );
            let y = targets((&reward, &done, &disc), &q_next, per);
            assert_eq!(bits(&y), bits(&y_ref), "targets, case {case}");
            let err: Vec<f32> = q.iter().zip(&y).map(|(&q, &y)| q - y).collect();
            assert_eq!(bits(&err), bits(&err_ref), "errors, case {case}");
            let (value, slope) = loss_and_slope(loss, delta as f32, &err);
            assert_eq!(bits(&value), bits(&value_ref), "loss, case {case}");
            let terms = if mean { l } else { l * d } * b;
            let d_q = gradient(&slope, (weights.as_deref(), terms), (b, per, d));
            assert_eq!(bits(&d_q), bits(&d_q_ref), "gradient, case {case}");
            if loss == Loss::Huber {
                assert!(
                    err.iter().any(|e| e.abs() > delta as f32),
                    "a case past the Huber corner"
                );
            }
        }
    }
}
