//! PPO's update proven against an independent f64 computation: from a hand-built rollout and
//! the networks' parameters, GAE, the per-minibatch normalised advantages, the clipped
//! surrogate, the value loss and the entropy term are computed in f64 without the agent's
//! code and compared with the loss one update reports; the parameter change of one plain SGD
//! step (see `proofs_support`) is compared with the finite-difference gradient of that loss,
//! with and without gradient-norm clipping.

use crate::proofs_support;

use panda_rl::agent::nn::nets::Activation;
use panda_rl::agent::ppo::{Ppo, PpoConfig, Rollout};
use panda_rl::agent::Dims;
use panda_rl::rng::stream;
use proofs_support::*;
use rand::Rng as _;

const OBS: usize = 3;
const GOAL: usize = 2;
const D: usize = OBS + GOAL;
const ACT: usize = 2;
const T: usize = 8;
const SEED: u64 = 7;
const GAMMA: f64 = 0.9;
const LAMBDA: f64 = 0.8;
const CLIP: f64 = 0.2;
const ENT: f64 = 0.05;
const VF: f64 = 0.5;

fn dims() -> Dims {
    Dims {
        obs: OBS,
        goal: GOAL,
        action: ACT,
    }
}

fn config(batch_size: usize, lr: f64, adam_eps: f64, max_grad_norm: f64) -> PpoConfig {
    PpoConfig {
        lr,
        adam_eps,
        n_steps: T,
        batch_size,
        n_epochs: 1,
        gamma: GAMMA,
        gae_lambda: LAMBDA,
        clip_range: CLIP,
        ent_coef: ENT,
        vf_coef: VF,
        max_grad_norm,
        pi_net: vec![5],
        vf_net: vec![4],
        activation: Activation::Tanh,
        ortho_init: false,
        log_std_init: -0.3,
        ..PpoConfig::default()
    }
}

/// The f64 model: policy mean net, value net, log std, in one parameter vector.
struct Model {
    pi: Net,
    vf: Net,
    n_pi: usize,
    n_vf: usize,
}

impl Model {
    fn read(p: &Params) -> (Model, Vec<f64>) {
        let pi = Net::read(p, "pi", Act::Tanh);
        let vf = Net::read(p, "vf", Act::Tanh);
        let theta = [pi.theta.clone(), vf.theta.clone(), f64s(&p["log_std"])].concat();
        let (n_pi, n_vf) = (pi.theta.len(), vf.theta.len());
        (Model { pi, vf, n_pi, n_vf }, theta)
    }

    fn log_prob(&self, theta: &[f64], x: &[f64], a: &[f64]) -> f64 {
        let mean = self.pi.forward_with(&theta[..self.n_pi], x);
        let log_std = &theta[self.n_pi + self.n_vf..];
        (0..ACT)
            .map(|j| {
                let z = (a[j] - mean[j]) / log_std[j].exp();
                -0.5 * z * z - log_std[j] - 0.5 * (2.0 * std::f64::consts::PI).ln()
            })
            .sum()
    }

    fn value(&self, theta: &[f64], x: &[f64]) -> f64 {
        self.vf
            .forward_with(&theta[self.n_pi..self.n_pi + self.n_vf], x)[0]
    }

    fn entropy(&self, theta: &[f64]) -> f64 {
        theta[self.n_pi + self.n_vf..]
            .iter()
            .map(|ls| 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + ls)
            .sum()
    }
}

/// A rollout of T steps with two episode ends (one terminated: next value 0), old log-probs
/// offset from the current policy's by up to +-0.45 so that some ratios leave [0.8, 1.2].
fn rollout(model: &Model, theta: &[f64]) -> Rollout {
    let mut rng = stream(SEED, "ppo-proof-rollout", 0);
    let inputs: Vec<f32> = (0..T * D).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let actions: Vec<f32> = (0..T * ACT).map(|_| rng.gen_range(-1.2..1.2)).collect();
    let offsets = [0.45, -0.3, 0.05, -0.45, 0.25, -0.1, 0.35, -0.2];
    let log_probs = (0..T)
        .map(|t| {
            let x = f64s(&inputs[t * D..][..D]);
            let a = f64s(&actions[t * ACT..][..ACT]);
            (model.log_prob(theta, &x, &a) + offsets[t]) as f32
        })
        .collect();
    Rollout {
        inputs,
        actions,
        log_probs,
        values: vec![0.3, -0.2, 0.5, 0.1, 0.0, 0.4, -0.3, 0.2],
        rewards: vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        next_values: vec![-0.2, 0.5, 0.0, 0.0, 0.4, -0.3, 0.7, 0.25],
        episode_ends: vec![false, false, true, false, false, false, true, false],
    }
}

/// GAE in f64: delta_t = r_t + gamma V(s_{t+1}) - V(s_t), A_t = delta_t + gamma lambda
/// (1 - end_t) A_{t+1}; returns A_t + V(s_t).
fn gae_f64(r: &Rollout) -> (Vec<f64>, Vec<f64>) {
    let mut adv = vec![0.0; T];
    let mut next = 0.0;
    for t in (0..T).rev() {
        let delta =
            f64::from(r.rewards[t]) + GAMMA * f64::from(r.next_values[t]) - f64::from(r.values[t]);
        let carry = if r.episode_ends[t] { 0.0 } else { next };
        next = delta + GAMMA * LAMBDA * carry;
        adv[t] = next;
    }
    let ret = (0..T).map(|t| adv[t] + f64::from(r.values[t])).collect();
    (adv, ret)
}

/// How advantages are normalised.
#[derive(Clone, Copy, PartialEq)]
enum Norm {
    /// Within each minibatch (the rule).
    Minibatch,
    /// Over the whole rollout.
    Rollout,
    None,
}

/// (mean, unbiased std) of the entries `idx` of `v`.
fn mean_std(v: &[f64], idx: &[usize]) -> (f64, f64) {
    let m = idx.len() as f64;
    let mean = idx.iter().map(|&t| v[t]).sum::<f64>() / m;
    let var = idx.iter().map(|&t| (v[t] - mean).powi(2)).sum::<f64>() / (m - 1.0);
    (mean, var.sqrt())
}

/// The PPO loss of one minibatch `idx` in f64.
fn minibatch_loss(model: &Model, theta: &[f64], r: &Rollout, idx: &[usize], norm: Norm) -> f64 {
    let (adv, ret) = gae_f64(r);
    let m = idx.len() as f64;
    let a: Vec<f64> = idx.iter().map(|&t| adv[t]).collect();
    let all: Vec<usize> = (0..T).collect();
    let (mean, std) = match norm {
        Norm::Minibatch => mean_std(&adv, idx),
        Norm::Rollout => mean_std(&adv, &all),
        Norm::None => (0.0, 1.0 - 1e-8),
    };
    let mut policy = 0.0;
    let mut value = 0.0;
    for (k, &t) in idx.iter().enumerate() {
        let x = f64s(&r.inputs[t * D..][..D]);
        let act = f64s(&r.actions[t * ACT..][..ACT]);
        let adv_n = (a[k] - mean) / (std + 1e-8);
        let ratio = (model.log_prob(theta, &x, &act) - f64::from(r.log_probs[t])).exp();
        policy -= (adv_n * ratio).min(adv_n * ratio.clamp(1.0 - CLIP, 1.0 + CLIP)) / m;
        value += (ret[t] - model.value(theta, &x)).powi(2) / m;
    }
    policy - ENT * model.entropy(theta) + VF * value
}

#[test]
fn one_minibatch_loss_and_sgd_step_equal_the_f64_formulas() {
    // A large max_grad_norm (no clipping) and a small one (clipped to it).
    for max_norm in [1e9, 0.05] {
        let mut p = Ppo::new(
            config(T, SGD_RATE * HUGE_EPS, HUGE_EPS, max_norm),
            dims(),
            SEED,
        )
        .unwrap();
        let (model, theta) = Model::read(&params(p.parameter_values()));
        let r = rollout(&model, &theta);
        let all: Vec<usize> = (0..T).collect();
        // Some ratios are clipped, others not: both branches of the surrogate are exercised.
        let ratios: Vec<f64> = (0..T)
            .map(|t| {
                let x = f64s(&r.inputs[t * D..][..D]);
                let a = f64s(&r.actions[t * ACT..][..ACT]);
                (model.log_prob(&theta, &x, &a) - f64::from(r.log_probs[t])).exp()
            })
            .collect();
        assert!(ratios.iter().any(|q| (q - 1.0).abs() > CLIP));
        assert!(ratios.iter().any(|q| (q - 1.0).abs() < CLIP));

        p.set_rollout(r.clone()).unwrap();
        let stats = p.train_rollout().unwrap();
        assert_eq!(stats.gradient_steps, 1);
        let loss = |th: &[f64]| minibatch_loss(&model, th, &r, &all, Norm::Minibatch);
        assert_close("loss", stats.loss_sum, loss(&theta), 1e-5);
        assert!(
            (minibatch_loss(&model, &theta, &r, &all, Norm::None) - loss(&theta)).abs() > 1e-2,
            "advantage normalisation must matter in this rollout"
        );

        let (_, after) = Model::read(&params(p.parameter_values()));
        let grad = fd_grad(loss, &theta);
        let norm = grad.iter().map(|g| g * g).sum::<f64>().sqrt();
        // torch.nn.utils.clip_grad_norm_: g * max_norm / (norm + 1e-6) when that is below 1.
        let coef = (max_norm / (norm + 1e-6)).min(1.0);
        if max_norm < 1.0 {
            assert!(coef < 0.5, "the small norm must clip (norm {norm})");
        }
        let clipped: Vec<f64> = grad.iter().map(|g| g * coef).collect();
        assert_sgd_step("ppo parameters", &theta, &after, &clipped, SGD_RATE);
    }
}

/// Two minibatches of 4: the reported loss is the sum of the two minibatch losses, each with
/// its advantages normalised within the minibatch (the learning rate is so small that the
/// first step leaves the f32 parameters as they were). The minibatches are the agent's
/// shuffle, a Fisher-Yates pass of its own stream `ppo/shuffle`.
#[test]
fn advantages_are_normalised_per_minibatch() {
    let mut p = Ppo::new(config(4, 1e-12, 1e-5, 1e9), dims(), SEED).unwrap();
    let p0 = params(p.parameter_values());
    let (model, theta) = Model::read(&p0);
    let r = rollout(&model, &theta);
    let mut order: Vec<usize> = (0..T).collect();
    let mut rng = stream(SEED, "ppo/shuffle", 0);
    for i in (1..T).rev() {
        let j = rng.gen_range(0..=i);
        order.swap(i, j);
    }
    p.set_rollout(r.clone()).unwrap();
    let stats = p.train_rollout().unwrap();
    assert_eq!(stats.gradient_steps, 2);
    assert_eq!(
        params(p.parameter_values()),
        p0,
        "lr 1e-12 leaves f32 parameters"
    );
    let loss_sum = |norm: Norm| -> f64 {
        order
            .chunks(4)
            .map(|idx| minibatch_loss(&model, &theta, &r, idx, norm))
            .sum()
    };
    let per_minibatch = loss_sum(Norm::Minibatch);
    assert_close("loss sum", stats.loss_sum, per_minibatch, 1e-5);
    // Normalising over the whole rollout gives another loss: the test can tell them apart.
    let per_rollout = loss_sum(Norm::Rollout);
    assert!(
        (per_rollout - per_minibatch).abs() > 1e-2,
        "per-rollout {per_rollout} vs per-minibatch {per_minibatch}"
    );
}
