//! RBF-DQN's fused head pass (`rbf_dqn::head`) against an independent f64 computation: the
//! loss written out in f64 from the raw network outputs (dueling split, bound tanh(u)
//! centroids, softmax over -beta distance, squared or Huber TD loss, IS weights), and its
//! gradients by central finite differences of that f64 loss (no derivative formula shared).

use panda_rl::agent::rbf_dqn::head::{self, HeadBatch, HeadGrads, HeadLoss, HeadShape, RowScratch};
use panda_rl::rng::stream;
use rand::Rng as _;

const ROWS: usize = 5;
const N: usize = 6;
const A: usize = 3;
const BETA: f64 = 1.7;
const DELTA: f64 = 0.3;

/// One row's Q(s, a) in f64 from its value output and raw location output.
fn row_q(shape: &HeadShape, vout: &[f64], raw: &[f64], act: &[f64]) -> f64 {
    let v: Vec<f64> = if shape.dueling {
        let mean = vout[1..].iter().sum::<f64>() / N as f64;
        vout[1..].iter().map(|x| vout[0] + x - mean).collect()
    } else {
        vout.to_vec()
    };
    let bound = f64::from(shape.action_bound);
    let logits: Vec<f64> = (0..N)
        .map(|i| {
            let d2: f64 = (0..A)
                .map(|k| (bound * raw[i * A + k].tanh() - act[k]).powi(2))
                .sum();
            -BETA * (d2 + 1e-7).sqrt()
        })
        .collect();
    let top = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = logits.iter().map(|z| (z - top).exp()).collect();
    let total: f64 = e.iter().sum();
    (0..N).map(|i| e[i] / total * v[i]).sum()
}

/// One row's loss (before the IS weight).
fn row_loss(shape: &HeadShape, huber: bool, vout: &[f64], raw: &[f64], act: &[f64], y: f64) -> f64 {
    let err = row_q(shape, vout, raw, act) - y;
    if huber && err.abs() > DELTA {
        DELTA * (err.abs() - 0.5 * DELTA)
    } else if huber {
        0.5 * err * err
    } else {
        err * err
    }
}

struct Case {
    value_out: Vec<f32>,
    raw: Vec<f32>,
    actions: Vec<f32>,
    y: Vec<f32>,
    weights: Option<Vec<f32>>,
}

impl Case {
    fn loss(&self, shape: &HeadShape, huber: bool, vout: &[f64], raw: &[f64]) -> f64 {
        let nv = shape.value_outputs();
        let f = |x: &[f32]| x.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>();
        let act = f(&self.actions);
        (0..ROWS)
            .map(|b| {
                let w = self.weights.as_ref().map_or(1.0, |w| f64::from(w[b]));
                w * row_loss(
                    shape,
                    huber,
                    &vout[b * nv..][..nv],
                    &raw[b * N * A..][..N * A],
                    &act[b * A..][..A],
                    f64::from(self.y[b]),
                )
            })
            .sum::<f64>()
            / ROWS as f64
    }
}

fn draw(rng: &mut panda_rl::rng::Rng, len: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..len).map(|_| rng.gen_range(lo..hi)).collect()
}

/// Largest |got - want| over the entries, relative to the largest |want|.
fn rel_error(got: &[f32], want: &[f64]) -> f64 {
    let scale = want.iter().fold(0f64, |m, w| m.max(w.abs()));
    assert!(scale > 1e-6, "zero gradient");
    got.iter()
        .zip(want)
        .map(|(&g, w)| (f64::from(g) - w).abs() / scale)
        .fold(0.0, f64::max)
}

#[test]
fn fused_head_loss_and_gradients_equal_the_f64_formulas() {
    let mut rng = stream(21, "rbf-head-test", 0);
    let mut huber_sides = (0, 0);
    for case_index in 0..8 {
        let (huber, weighted, dueling) = (
            case_index & 1 == 1,
            case_index & 2 == 2,
            case_index & 4 == 4,
        );
        let bound = if case_index % 3 == 0 { 1.0 } else { 0.7 };
        let shape = HeadShape {
            num_centroids: N,
            action_dim: A,
            beta: BETA as f32,
            action_bound: bound,
            dueling,
        };
        let nv = shape.value_outputs();
        let case = Case {
            value_out: draw(&mut rng, ROWS * nv, -2.0, 2.0),
            raw: draw(&mut rng, ROWS * N * A, -1.5, 1.5),
            actions: draw(&mut rng, ROWS * A, -0.7, 0.7),
            y: draw(&mut rng, ROWS, -1.0, 1.0),
            weights: weighted.then(|| draw(&mut rng, ROWS, 0.2, 1.0)),
        };
        let unit: Vec<f32> = case.raw.iter().map(|x| x.tanh()).collect();
        let (mut error, mut dv, mut dl) = (
            vec![0f32; ROWS],
            vec![0f32; ROWS * nv],
            vec![0f32; ROWS * N * A],
        );
        let loss_kind = if huber {
            HeadLoss::Huber {
                delta: DELTA as f32,
            }
        } else {
            HeadLoss::Squared
        };
        let batch = HeadBatch {
            value_out: &case.value_out,
            unit: &unit,
            actions: &case.actions,
            y: &case.y,
            weights: case.weights.as_deref(),
        };
        let mut grads = HeadGrads {
            error: &mut error,
            d_value_out: &mut dv,
            d_location_out: &mut dl,
        };
        let loss = head::loss_and_grads(
            &shape,
            loss_kind,
            &batch,
            &mut RowScratch::default(),
            &mut grads,
        );

        let vout: Vec<f64> = case.value_out.iter().map(|&x| f64::from(x)).collect();
        let raw: Vec<f64> = case.raw.iter().map(|&x| f64::from(x)).collect();
        let want = case.loss(&shape, huber, &vout, &raw);
        let label = format!("huber {huber}, weighted {weighted}, dueling {dueling}, bound {bound}");
        assert!(
            (loss - want).abs() <= 1e-5 * want.abs(),
            "{label}: loss {loss} vs {want}"
        );
        // Q - y per row.
        let act: Vec<f64> = case.actions.iter().map(|&x| f64::from(x)).collect();
        for (b, &e) in error.iter().enumerate() {
            let q = row_q(
                &shape,
                &vout[b * nv..][..nv],
                &raw[b * N * A..][..N * A],
                &act[b * A..][..A],
            );
            let want = q - f64::from(case.y[b]);
            assert!(
                (f64::from(e) - want).abs() <= 1e-5,
                "{label}: error row {b}: {e} vs {want}"
            );
            if huber {
                if f64::from(e).abs() > DELTA {
                    huber_sides.1 += 1;
                } else {
                    huber_sides.0 += 1;
                }
            }
        }
        let h = 1e-6;
        let fd = |vout: &[f64], raw: &[f64], which: usize, i: usize| {
            let (mut vp, mut rp) = (vout.to_vec(), raw.to_vec());
            let (mut vm, mut rm) = (vout.to_vec(), raw.to_vec());
            if which == 0 {
                vp[i] += h;
                vm[i] -= h;
            } else {
                rp[i] += h;
                rm[i] -= h;
            }
            (case.loss(&shape, huber, &vp, &rp) - case.loss(&shape, huber, &vm, &rm)) / (2.0 * h)
        };
        let want_dv: Vec<f64> = (0..vout.len()).map(|i| fd(&vout, &raw, 0, i)).collect();
        let want_dl: Vec<f64> = (0..raw.len()).map(|i| fd(&vout, &raw, 1, i)).collect();
        // f32 arithmetic against f64: a few units of 1e-7 relative; finite differences 1e-9.
        let (ev, el) = (rel_error(&dv, &want_dv), rel_error(&dl, &want_dl));
        assert!(
            ev < 1e-5,
            "{label}: value-output gradient, relative error {ev}"
        );
        assert!(
            el < 1e-5,
            "{label}: location-output gradient, relative error {el}"
        );
    }
    assert!(
        huber_sides.0 > 0 && huber_sides.1 > 0,
        "Huber cases on both sides of delta: {huber_sides:?}"
    );
}
