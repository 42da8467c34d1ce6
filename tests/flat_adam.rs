//! Adam over flat parameters (`Adam::over_flat`, the fused pass TD3 and SAC use) against the
//! per-tensor Adam and an f64 hand computation of PyTorch's rule; its checkpoint resumes bit
//! for bit; the flattened networks' weights are views of the flat tensor.

use panda_rl::agent::nets::{flatten_parameters, to_vec, Init, Mlp};
use panda_rl::agent::optim::{Adam, ParamGroup};
use panda_rl::rng::stream;
use panda_rl::store::checkpoint::Checkpoint;
use rand::Rng as _;
use tch::Tensor;

const SIZES: [usize; 4] = [5, 7, 6, 2];
const LR: f64 = 3e-3;

fn net(seed: u64) -> Mlp {
    Mlp::new(
        &SIZES,
        |_| Init::TorchDefault,
        &mut stream(seed, "flat-adam", 0),
    )
}

/// Gradients for `steps` steps, one vector per parameter of `net`.
fn gradients(mlp: &Mlp, steps: usize) -> Vec<Vec<Vec<f32>>> {
    let mut rng = stream(9, "flat-adam/grads", 0);
    (0..steps)
        .map(|_| {
            mlp.parameters()
                .iter()
                .map(|p| {
                    (0..p.numel())
                        .map(|_| rng.gen_range(-2.0f32..2.0))
                        .collect()
                })
                .collect()
        })
        .collect()
}

fn as_tensors(mlp: &Mlp, g: &[Vec<f32>]) -> Vec<Tensor> {
    mlp.parameters()
        .iter()
        .zip(g)
        .map(|(p, g)| Tensor::of_slice(g).reshape(&p.size()))
        .collect()
}

fn flat_adam(mlp: &mut Mlp) -> (Tensor, Adam) {
    let flat = flatten_parameters(&mut [mlp]);
    let adam = Adam::over_flat(&flat, mlp.parameters(), LR, 0.9, 0.999, 1e-8);
    (flat, adam)
}

fn values(mlp: &Mlp) -> Vec<f32> {
    mlp.parameters().iter().flat_map(to_vec).collect()
}

#[test]
fn flat_adam_is_the_per_tensor_rule_and_matches_f64() {
    let steps = 6;
    let mut a = net(1);
    let b = net(1);
    let start = values(&a);
    let grads = gradients(&a, steps);
    let (flat, mut fa) = flat_adam(&mut a);
    assert_eq!(to_vec(&flat), start, "flattening keeps the values");
    let mut pa = Adam::new(vec![ParamGroup::new(b.parameters(), LR)], 0.9, 0.999, 1e-8);
    for g in &grads {
        fa.step_with(&[as_tensors(&a, g)]);
        pa.step_with(&[as_tensors(&b, g)]);
    }
    assert_eq!(fa.steps(), steps as u64);
    let (got, per_tensor) = (values(&a), values(&b));
    assert_eq!(
        to_vec(&flat),
        got,
        "the weights are views of the flat tensor"
    );
    assert_ne!(got, start);
    // Independent f64 Adam: m, v, bias corrections, p -= lr/(1-b1^t) m/(sqrt(v)/sqrt(1-b2^t)+eps).
    let flat_grads: Vec<Vec<f64>> = grads
        .iter()
        .map(|g| g.iter().flatten().map(|&x| f64::from(x)).collect())
        .collect();
    let mut p: Vec<f64> = start.iter().map(|&x| f64::from(x)).collect();
    let (mut m, mut v) = (vec![0f64; p.len()], vec![0f64; p.len()]);
    for (t, g) in flat_grads.iter().enumerate() {
        let t = t as i32 + 1;
        for i in 0..p.len() {
            m[i] = 0.9 * m[i] + 0.1 * g[i];
            v[i] = 0.999 * v[i] + 0.001 * g[i] * g[i];
            let denom = v[i].sqrt() / (1.0 - 0.999f64.powi(t)).sqrt() + 1e-8;
            p[i] -= LR / (1.0 - 0.9f64.powi(t)) * m[i] / denom;
        }
    }
    for (i, ((&f, &pt), &want)) in got.iter().zip(&per_tensor).zip(&p).enumerate() {
        // f32 rounding of 6 steps of size ~lr: far below one step.
        assert!(
            (f64::from(f) - want).abs() < 1e-6,
            "{i}: flat {f} vs f64 {want}"
        );
        assert!((f - pt).abs() <= 1e-6, "{i}: flat {f} vs per-tensor {pt}");
    }
}

#[test]
fn flat_adam_checkpoint_resumes_bit_for_bit() {
    let grads = gradients(&net(2), 6);
    let mut a = net(2);
    let (_fa_flat, mut fa) = flat_adam(&mut a);
    for g in &grads[..3] {
        fa.step_with(&[as_tensors(&a, g)]);
    }
    let mut ck = Checkpoint::new();
    fa.save(&mut ck, "opt");
    let mid = values(&a);
    for g in &grads[3..] {
        fa.step_with(&[as_tensors(&a, g)]);
    }
    // A fresh network with the saved parameters and a fresh optimizer loading the state.
    let mut b = net(3);
    let (flat_b, mut fb) = flat_adam(&mut b);
    tch::no_grad(|| flat_b.shallow_clone().copy_(&Tensor::of_slice(&mid)));
    fb.load(
        &Checkpoint::from_bytes(&ck.to_bytes(), "mem").unwrap(),
        "opt",
    )
    .unwrap();
    assert_eq!(fb.steps(), 3);
    for g in &grads[3..] {
        fb.step_with(&[as_tensors(&b, g)]);
    }
    assert_eq!(values(&a), values(&b));
}
