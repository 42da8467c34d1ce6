//! Adam over flat parameters (`Adam::over_flat`, the fused pass TD3 and SAC use) against the
//! per-tensor Adam and an f64 hand computation of PyTorch's rule; its checkpoint resumes bit
//! for bit; the flattened networks' weights are views of the flat tensor.
//! The per-tensor Adam and AdamW, whose step on plain tensors is one pass (`rbf_simd::step`),
//! have the bits of the LibTorch operations they run on other layouts.

use panda_rl::agent::nn::nets::{flatten_parameters, to_vec, Init, Mlp};
use panda_rl::agent::nn::optim::{Adam, AdamW, ParamGroup};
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

/// Parameters of 3 x 5 and 7 with the same values twice: plain tensors (the one-pass step) and
/// strided views (not contiguous: LibTorch's per-tensor operations).
fn plain_and_strided() -> (Vec<Tensor>, Vec<Tensor>) {
    let mut rng = stream(4, "adam-layouts", 0);
    let a: Vec<f32> = (0..15).map(|_| rng.gen_range(-1.0f32..1.0)).collect();
    let b: Vec<f32> = (0..7).map(|_| rng.gen_range(-1.0f32..1.0)).collect();
    let plain = vec![Tensor::of_slice(&a).reshape(&[3, 5]), Tensor::of_slice(&b)];
    let strided = vec![
        Tensor::of_slice(&a).reshape(&[3, 5]).tr().contiguous().tr(),
        Tensor::of_slice(&b.iter().flat_map(|&x| [x, 0.0]).collect::<Vec<f32>>())
            .reshape(&[7, 2])
            .select(1, 0),
    ];
    assert_eq!(strided[0].stride(), vec![1, 3]);
    assert_eq!(strided[1].stride(), vec![2]);
    (plain, strided)
}

fn handles(ts: &[Tensor]) -> Vec<Tensor> {
    ts.iter().map(Tensor::shallow_clone).collect()
}

fn bits(ts: &[Tensor]) -> Vec<u32> {
    ts.iter().flat_map(to_vec).map(f32::to_bits).collect()
}

#[test]
fn one_pass_adam_and_adamw_have_the_bits_of_the_tensor_operations() {
    let mut rng = stream(5, "adam-layouts/grads", 0);
    let grads: Vec<Vec<Vec<f32>>> = (0..4)
        .map(|_| {
            [15, 7]
                .iter()
                .map(|&n| (0..n).map(|_| rng.gen_range(-2.0f32..2.0)).collect())
                .collect()
        })
        .collect();
    let shaped = |g: &[Vec<f32>]| {
        vec![
            Tensor::of_slice(&g[0]).reshape(&[3, 5]),
            Tensor::of_slice(&g[1]),
        ]
    };
    // Adam from given gradients.
    let (plain, strided) = plain_and_strided();
    let mut a = Adam::new(vec![ParamGroup::new(handles(&plain), LR)], 0.9, 0.999, 1e-8);
    let mut b = Adam::new(
        vec![ParamGroup::new(handles(&strided), LR)],
        0.9,
        0.999,
        1e-8,
    );
    let start = bits(&plain);
    for g in &grads {
        a.step_with(&[shaped(g)]);
        b.step_with(&[shaped(g)]);
    }
    assert_ne!(bits(&plain), start);
    assert_eq!(bits(&plain), bits(&strided));
    // AdamW from the gradients the parameters hold, with weight decay.
    let (plain, strided) = plain_and_strided();
    let leaves = |ts: Vec<Tensor>| -> Vec<Tensor> {
        ts.into_iter().map(|t| t.set_requires_grad(true)).collect()
    };
    let (plain, strided) = (leaves(plain), leaves(strided));
    let mut a = AdamW::new(
        vec![ParamGroup::new(handles(&plain), LR)],
        0.9,
        0.999,
        1e-8,
        0.1,
    );
    let mut b = AdamW::new(
        vec![ParamGroup::new(handles(&strided), LR)],
        0.9,
        0.999,
        1e-8,
        0.1,
    );
    for g in &grads {
        for (opt, ps) in [(&mut a, &plain), (&mut b, &strided)] {
            opt.zero_grad();
            let loss = ps
                .iter()
                .zip(shaped(g))
                .map(|(p, w)| (p * w).sum(tch::Kind::Float))
                .reduce(|x, y| x + y)
                .unwrap();
            loss.backward();
            opt.step();
        }
    }
    assert_eq!(bits(&plain), bits(&strided));
}
