//! RBF-DQN proven against an independent f64 computation of its formulas, from the networks'
//! parameters: Q(s, a) = sum_i softmax_i(-beta sqrt(||a - a_i(s)||^2 + 1e-7)) v_i(s) with
//! centroids a_i(s) = tanh(location(s)), the target y = r + gamma (1 - done) max_j
//! Q_target(s', a_j) over the target net's own centroids (not through `best_centroids`), the
//! weighted loss, and one plain SGD step (see `proofs_support`) against its gradient.

use crate::proofs_support;

use panda_rl::agent::rbf_dqn::{RbfDqn, RbfDqnConfig};
use panda_rl::rng::stream;
use panda_rl::store::checkpoint::Checkpoint;
use proofs_support::*;
use rand::Rng as _;

const OBS: usize = 3;
const GOAL: usize = 2;
const ACT: usize = 2;
const N: usize = 5;
const BETA: f64 = 2.5;
const GAMMA: f64 = 0.9;

fn config() -> RbfDqnConfig {
    RbfDqnConfig {
        num_centroids: N,
        beta: BETA,
        lr: SGD_RATE * HUGE_EPS,
        lr_location: 0.5 * SGD_RATE * HUGE_EPS,
        rmsprop_eps: HUGE_EPS,
        gamma: GAMMA,
        tau: 0.3,
        dropout: 0.0,
        value_hidden: vec![6],
        location_hidden: vec![6],
        batch_size: 6,
        ..RbfDqnConfig::default()
    }
}

/// One head pair in f64.
struct Heads {
    value: Net,
    location: Net,
}

impl Heads {
    fn read(p: &Params, prefix: &str) -> Heads {
        Heads {
            value: Net::read(p, &format!("{prefix}/value"), Act::Relu),
            location: Net::read(p, &format!("{prefix}/location"), Act::Relu),
        }
    }

    /// (values N, centroids N x A) with the given parameters.
    fn outputs(&self, tv: &[f64], tl: &[f64], x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let v = self.value.forward_with(tv, x);
        let c = self
            .location
            .forward_with(tl, x)
            .iter()
            .map(|u| u.tanh())
            .collect();
        (v, c)
    }
}

/// The RBF formula at one action.
fn rbf_q(v: &[f64], c: &[f64], a: &[f64], beta: f64) -> f64 {
    let n = v.len();
    let act = a.len();
    let logits: Vec<f64> = (0..n)
        .map(|i| {
            let d2: f64 = (0..act).map(|k| (a[k] - c[i * act + k]).powi(2)).sum();
            -beta * (d2 + 1e-7).sqrt()
        })
        .collect();
    let top = logits.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x));
    let w: Vec<f64> = logits.iter().map(|l| (l - top).exp()).collect();
    let total: f64 = w.iter().sum();
    (0..n).map(|i| w[i] / total * v[i]).sum()
}

/// max_j Q(s, a_j) over the net's own centroids.
fn max_over_centroids(v: &[f64], c: &[f64], act: usize, beta: f64) -> f64 {
    (0..v.len())
        .map(|j| rbf_q(v, c, &c[j * act..(j + 1) * act], beta))
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn update_target_loss_and_sgd_step_equal_the_f64_formulas() {
    for weighted in [false, true] {
        let b = hand_batch(weighted);
        let mut l = RbfDqn::new(config(), OBS, GOAL, ACT, 3).unwrap();
        let mut ck = Checkpoint::new();
        l.save(&mut ck, "p");
        perturb(&mut ck, "p/networks", "target/", 0.1);
        l.load(&ck, "p").unwrap();
        let p0 = params(l.parameter_values());
        let online = Heads::read(&p0, "online");
        let target = Heads::read(&p0, "target");
        assert_ne!(online.value.theta, target.value.theta);

        let n = b.size;
        let xs: Vec<Vec<f64>> = (0..n)
            .map(|i| input(&b.obs, &b.desired_goal, i, OBS, GOAL))
            .collect();
        let y: Vec<f64> = (0..n)
            .map(|i| {
                let x_next = input(&b.next_obs, &b.desired_goal, i, OBS, GOAL);
                let (v, c) = target.outputs(&target.value.theta, &target.location.theta, &x_next);
                let best = max_over_centroids(&v, &c, ACT, BETA);
                f64::from(b.reward[i]) + GAMMA * (1.0 - f64::from(b.done[i])) * best
            })
            .collect();
        let split = online.value.theta.len();
        let errors = |theta: &[f64]| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let (v, c) = online.outputs(&theta[..split], &theta[split..], &xs[i]);
                    rbf_q(&v, &c, &f64s(&b.action[i * ACT..][..ACT]), BETA) - y[i]
                })
                .collect()
        };
        let loss = |theta: &[f64]| weighted_mse(&errors(theta), &b.weights);
        let theta: Vec<f64> = [online.value.theta.clone(), online.location.theta.clone()].concat();

        let out = l.update(&b).unwrap();
        assert_close("loss", out.loss, loss(&theta), 1e-5);
        for (i, e) in errors(&theta).iter().enumerate() {
            assert_close("|Q - y|", f64::from(out.td_errors[i]), e.abs(), 1e-5);
        }

        let p1 = params(l.parameter_values());
        let after = Heads::read(&p1, "online");
        let grad = fd_grad(loss, &theta);
        assert_sgd_step(
            "value head",
            &online.value.theta,
            &after.value.theta,
            &grad[..split],
            SGD_RATE,
        );
        assert_sgd_step(
            "location head",
            &online.location.theta,
            &after.location.theta,
            &grad[split..],
            0.5 * SGD_RATE,
        );
    }
}

/// `q_values` at arbitrary actions and `centroids_and_values` equal the f64 formula.
#[test]
fn q_at_arbitrary_actions_equals_the_f64_formula() {
    let l = RbfDqn::new(config(), OBS, GOAL, ACT, 4).unwrap();
    let p = params(l.parameter_values());
    let online = Heads::read(&p, "online");
    let mut rng = stream(4, "rbf-proof", 0);
    for _ in 0..5 {
        let x: Vec<f32> = (0..OBS + GOAL).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let actions: Vec<f32> = (0..20 * ACT).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let (v, c) = online.outputs(&online.value.theta, &online.location.theta, &f64s(&x));
        let (c32, v32) = l.centroids_and_values(&x);
        for (got, want) in c32.iter().zip(&c).chain(v32.iter().zip(&v)) {
            assert_close("head output", f64::from(*got), *want, 1e-5);
        }
        let got = l.q_values(&x, &actions);
        for m in 0..20 {
            let want = rbf_q(&v, &c, &f64s(&actions[m * ACT..][..ACT]), BETA);
            assert_close("Q(s, a)", f64::from(got[m]), want, 1e-5);
        }
        // The greedy action is the f64 best centroid.
        let greedy = f64s(&l.greedy_action(&x));
        let best = max_over_centroids(&v, &c, ACT, BETA);
        assert_close("Q(s, greedy)", rbf_q(&v, &c, &greedy, BETA), best, 1e-5);
    }
}

/// `optimizer: rmsprop | adam`. From zero state the first step of each is known in closed
/// form: RMSprop lr g / (sqrt(1 - alpha) |g| + eps), i.e. lr / 0.1 = 10 lr per coordinate for
/// alpha 0.99; Adam lr g / (|g| + eps), i.e. lr. Both against the sign of the f64 gradient,
/// each head with its own rate. A checkpoint of one optimizer does not load into the other.
#[test]
fn optimizer_option_selects_rmsprop_or_adam() {
    use panda_rl::agent::rbf_dqn::OptimizerKind;
    let b = hand_batch(false);
    let mut saved = Vec::new();
    for (kind, factor) in [(OptimizerKind::Rmsprop, 10.0), (OptimizerKind::Adam, 1.0)] {
        let cfg = RbfDqnConfig {
            optimizer: kind,
            lr: 1e-3,
            lr_location: 4e-4,
            rmsprop_eps: 1e-8,
            ..config()
        };
        let mut l = RbfDqn::new(cfg, OBS, GOAL, ACT, 3).unwrap();
        let p0 = params(l.parameter_values());
        let online = Heads::read(&p0, "online");
        let target = Heads::read(&p0, "target");
        let y: Vec<f64> = (0..b.size)
            .map(|i| {
                let x_next = input(&b.next_obs, &b.desired_goal, i, OBS, GOAL);
                let (v, c) = target.outputs(&target.value.theta, &target.location.theta, &x_next);
                f64::from(b.reward[i])
                    + GAMMA * (1.0 - f64::from(b.done[i])) * max_over_centroids(&v, &c, ACT, BETA)
            })
            .collect();
        let split = online.value.theta.len();
        let loss = |theta: &[f64]| -> f64 {
            let e: Vec<f64> = (0..b.size)
                .map(|i| {
                    let x = input(&b.obs, &b.desired_goal, i, OBS, GOAL);
                    let (v, c) = online.outputs(&theta[..split], &theta[split..], &x);
                    rbf_q(&v, &c, &f64s(&b.action[i * ACT..][..ACT]), BETA) - y[i]
                })
                .collect();
            weighted_mse(&e, &b.weights)
        };
        let theta: Vec<f64> = [online.value.theta.clone(), online.location.theta.clone()].concat();
        let grad = fd_grad(loss, &theta);
        l.update(&b).unwrap();
        let p1 = params(l.parameter_values());
        let after = Heads::read(&p1, "online");
        let moved: Vec<f64> = [after.value.theta.clone(), after.location.theta.clone()].concat();
        let mut checked = 0;
        for k in 0..theta.len() {
            if grad[k].abs() < 1e-4 {
                continue;
            }
            let lr = if k < split { 1e-3 } else { 4e-4 };
            let want = -factor * lr * grad[k].signum();
            let step = moved[k] - theta[k];
            assert!(
                (step - want).abs() <= 0.01 * lr * factor + 4e-7,
                "{kind:?}: parameter {k} moved by {step:e}, expected {want:e}"
            );
            checked += 1;
        }
        assert!(
            checked > theta.len() / 2,
            "{kind:?}: only {checked} checked"
        );
        let mut ck = Checkpoint::new();
        l.save(&mut ck, "p");
        saved.push(ck);
    }
    let mut adam = RbfDqn::new(
        RbfDqnConfig {
            optimizer: OptimizerKind::Adam,
            ..config()
        },
        OBS,
        GOAL,
        ACT,
        3,
    )
    .unwrap();
    let before = adam.parameter_values();
    assert!(
        adam.load(&saved[0], "p").is_err(),
        "RMSprop state into Adam"
    );
    assert_eq!(
        adam.parameter_values(),
        before,
        "a failed load changes nothing"
    );
    adam.load(&saved[1], "p").unwrap();
    let parsed: RbfDqnConfig = serde_yaml::from_str("optimizer: adam").unwrap();
    assert_eq!(parsed.optimizer, OptimizerKind::Adam);
    let e = serde_yaml::from_str::<RbfDqnConfig>("optimizer: sgd")
        .unwrap_err()
        .to_string();
    assert!(e.contains("rmsprop") && e.contains("adam"), "{e}");
}
