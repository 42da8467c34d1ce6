//! Independent f64 arithmetic for the learner proofs: MLP forward passes read from a learner's
//! parameters, central finite-difference gradients, and the check that one optimizer step was
//! the plain SGD step p <- p - lr g. Nothing here calls the learners' math.
//!
//! Plain SGD from the learners' own optimizers: the first Adam (or RMSprop) step is
//! lr g / (|g| + eps) (RMSprop: lr g / (sqrt(1 - alpha) |g| + eps)); with eps = E far above
//! every |g| and lr = L E it is L g to a relative 1e-7 (|g| / E), i.e. SGD with rate L.
#![allow(dead_code)]

use panda_rl::buffer::Batch;
use panda_rl::store::checkpoint::Checkpoint;
use std::collections::HashMap;
use tch::Tensor;

/// The Adam / RMSprop eps that turns their first step into SGD (see the module doc).
pub const HUGE_EPS: f64 = 1e8;
/// The SGD rate L of that first step.
pub const SGD_RATE: f64 = 1e-2;

pub type Params = HashMap<String, Vec<f32>>;

pub fn params(list: Vec<(String, Vec<f32>)>) -> Params {
    list.into_iter().collect()
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Act {
    Relu,
    Tanh,
}

/// An MLP's layer sizes and its parameters flattened in f64 (weight out x in, then bias, per
/// layer), as the learners name them: `<prefix>/<layer>/weight`, `<prefix>/<layer>/bias`.
#[derive(Debug, Clone)]
pub struct Net {
    pub sizes: Vec<usize>,
    pub theta: Vec<f64>,
    pub act: Act,
}

impl Net {
    pub fn read(p: &Params, prefix: &str, act: Act) -> Net {
        let mut sizes = Vec::new();
        let mut theta = Vec::new();
        for l in 0.. {
            let Some(w) = p.get(&format!("{prefix}/{l}/weight")) else {
                break;
            };
            let b = &p[&format!("{prefix}/{l}/bias")];
            if l == 0 {
                sizes.push(w.len() / b.len());
            }
            sizes.push(b.len());
            theta.extend(w.iter().map(|&x| f64::from(x)));
            theta.extend(b.iter().map(|&x| f64::from(x)));
        }
        assert!(sizes.len() >= 2, "no network {prefix}");
        Net { sizes, theta, act }
    }

    /// The network's output for one input, with parameters `theta` (same layout as self's).
    pub fn forward_with(&self, theta: &[f64], x: &[f64]) -> Vec<f64> {
        assert_eq!(x.len(), self.sizes[0]);
        let mut h = x.to_vec();
        let mut off = 0;
        let last = self.sizes.len() - 2;
        for (l, io) in self.sizes.windows(2).enumerate() {
            let (i, o) = (io[0], io[1]);
            let w = &theta[off..off + i * o];
            let b = &theta[off + i * o..off + i * o + o];
            off += i * o + o;
            let mut out: Vec<f64> = (0..o)
                .map(|r| b[r] + (0..i).map(|c| w[r * i + c] * h[c]).sum::<f64>())
                .collect();
            if l < last {
                for v in &mut out {
                    *v = match self.act {
                        Act::Relu => v.max(0.0),
                        Act::Tanh => v.tanh(),
                    };
                }
            }
            h = out;
        }
        h
    }

    pub fn forward(&self, x: &[f64]) -> Vec<f64> {
        self.forward_with(&self.theta, x)
    }
}

/// Central differences of `f` at `theta` (step 1e-6; f64 keeps the error near 1e-9).
pub fn fd_grad(f: impl Fn(&[f64]) -> f64, theta: &[f64]) -> Vec<f64> {
    let h = 1e-6;
    let mut t = theta.to_vec();
    (0..theta.len())
        .map(|k| {
            let orig = t[k];
            t[k] = orig + h;
            let up = f(&t);
            t[k] = orig - h;
            let down = f(&t);
            t[k] = orig;
            (up - down) / (2.0 * h)
        })
        .collect()
}

/// Asserts that `after - before == -rate * grad` for every parameter, within f32 rounding,
/// and that the gradient is not negligible (so the check means something).
pub fn assert_sgd_step(what: &str, before: &[f64], after: &[f64], grad: &[f64], rate: f64) {
    assert_eq!(before.len(), grad.len(), "{what}: sizes");
    assert_eq!(after.len(), grad.len(), "{what}: sizes");
    let scale = grad.iter().fold(0f64, |m, g| m.max((rate * g).abs()));
    assert!(
        scale > 1e-5,
        "{what}: gradient too small to test ({scale:e})"
    );
    for k in 0..grad.len() {
        let step = after[k] - before[k];
        let want = -rate * grad[k];
        assert!(
            (step - want).abs() <= 1e-3 * scale + 4e-7,
            "{what}: parameter {k} moved by {step:e}, the SGD step on the f64 gradient is {want:e} \
             (largest step {scale:e})"
        );
    }
}

/// Asserts |got - want| <= tol * max(1, |want|).
pub fn assert_close(what: &str, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol * want.abs().max(1.0),
        "{what}: got {got}, independent computation {want}"
    );
}

/// Row i of the input observation ++ goal, in f64.
pub fn input(obs: &[f32], goal: &[f32], i: usize, o: usize, g: usize) -> Vec<f64> {
    obs[i * o..(i + 1) * o]
        .iter()
        .chain(&goal[i * g..(i + 1) * g])
        .map(|&x| f64::from(x))
        .collect()
}

/// A hand-built batch of 6 transitions with obs 3, goal 2, action 2: mixed rewards, two done
/// flags, and PER-like weights when `weighted`.
pub fn hand_batch(weighted: bool) -> Batch {
    let n = 6;
    let obs = vec![
        0.1, -0.4, 0.7, 0.9, 0.2, -0.3, -0.6, 0.5, 0.05, 0.3, 0.3, -0.8, -0.2, -0.9, 0.4, 0.6,
        -0.1, 0.2,
    ];
    let next_obs = vec![
        0.2, -0.3, 0.6, 0.8, 0.1, -0.2, -0.5, 0.6, 0.15, 0.4, 0.2, -0.7, -0.3, -0.8, 0.5, 0.5, 0.0,
        0.3,
    ];
    let desired_goal = vec![
        0.5, -0.5, 0.1, 0.9, -0.7, 0.3, 0.0, 0.0, 0.8, 0.8, -0.4, -0.6,
    ];
    let action = vec![
        0.3, -0.7, 0.9, 0.1, -0.2, -0.95, 0.0, 0.5, -0.6, 0.6, 0.75, -0.25,
    ];
    Batch {
        size: n,
        obs_dim: 3,
        goal_dim: 2,
        action_dim: 2,
        obs,
        action,
        reward: vec![0.0, 1.0, 0.0, 0.5, 1.0, -0.25],
        next_obs,
        desired_goal,
        done: vec![0.0, 1.0, 0.0, 0.0, 1.0, 0.0],
        weights: if weighted {
            vec![0.9, 0.4, 1.0, 0.65, 0.8, 0.55]
        } else {
            vec![1.0; n]
        },
        indices: (0..n).collect(),
        relabelled: vec![false; n],
    }
}

/// Adds a fixed perturbation to every tensor of section `section` whose name contains
/// `pattern` (for example the target networks, so that they differ from the online ones).
pub fn perturb(ck: &mut Checkpoint, section: &str, pattern: &str, size: f64) {
    let tensors = ck.get_tensors(section).unwrap();
    let mut k = 0u64;
    let changed: Vec<(String, Tensor)> = tensors
        .into_iter()
        .map(|(name, t)| {
            if !name.contains(pattern) {
                return (name, t);
            }
            let n = t.numel();
            let delta: Vec<f32> = (0..n)
                .map(|_| {
                    k += 1;
                    (size * ((k as f64) * 0.7).sin()) as f32
                })
                .collect();
            let d = Tensor::of_slice(&delta).reshape(&t.size());
            (name, t + d)
        })
        .collect();
    ck.put_tensors(section, &changed);
}

/// The weighted mean of squares sum_i w_i e_i^2 / n.
pub fn weighted_mse(errors: &[f64], weights: &[f32]) -> f64 {
    errors
        .iter()
        .zip(weights)
        .map(|(e, &w)| f64::from(w) * e * e)
        .sum::<f64>()
        / errors.len() as f64
}

pub fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}
