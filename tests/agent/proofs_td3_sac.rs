//! TD3's and SAC's update formulas proven against an independent f64 computation: from a
//! hand-built batch and the networks' parameters (targets made to differ from the online nets),
//! the target y, the critic loss, the actor loss and SAC's entropy-coefficient loss are computed
//! in f64 without the learners' code and compared with what one update reports; the parameter
//! change of that update, a plain SGD step (see `proofs_support`), is compared with the
//! finite-difference gradient of each f64 loss.

use crate::proofs_support;

use panda_rl::agent::nn::gaussian::normal_vec;
use panda_rl::agent::sac::{AutoOr, Sac, SacConfig};
use panda_rl::agent::td3::{Td3, Td3Config};
use panda_rl::rng::stream;
use panda_rl::store::checkpoint::Checkpoint;
use proofs_support::*;

const OBS: usize = 3;
const GOAL: usize = 2;
const ACT: usize = 2;
const SEED: u64 = 5;
const GAMMA: f64 = 0.9;

/// Q_i(x, a) of a critic on x ++ a.
fn q(net: &Net, theta: &[f64], x: &[f64], a: &[f64]) -> f64 {
    let mut xa = x.to_vec();
    xa.extend_from_slice(a);
    net.forward_with(theta, &xa)[0]
}

/// The two critics `{prefix}0` and `{prefix}1` (both learners name their twins so).
fn critic_pair(p0: &Params, prefix: &str) -> [Net; 2] {
    [0, 1].map(|i| Net::read(p0, &format!("{prefix}{i}"), Act::Relu))
}

fn td3_config() -> Td3Config {
    Td3Config {
        lr: SGD_RATE * HUGE_EPS,
        adam_eps: HUGE_EPS,
        gamma: GAMMA,
        tau: 0.3,
        batch_size: 6,
        policy_delay: 1,
        target_policy_noise: 0.3,
        target_noise_clip: 0.4,
        net_arch: vec![6, 5],
        ..Td3Config::default()
    }
}

/// y = r + gamma (1 - done) min_i Q'_i(s', clip(pi'(s') + clip(noise), -1, 1)); critic loss
/// sum_i mean w (Q_i - y)^2; actor loss -mean Q_1(s, pi(s)) through the updated critic;
/// targets move by tau.
#[test]
fn td3_update_equals_the_f64_formulas_and_steps_along_their_gradients() {
    for weighted in [false, true] {
        let b = hand_batch(weighted);
        let mut l = Td3::new(td3_config(), OBS, GOAL, ACT, SEED).unwrap();
        let mut ck = Checkpoint::new();
        l.save(&mut ck, "p");
        perturb(&mut ck, "p/networks", "_target", 0.15);
        l.load(&ck, "p").unwrap();
        let p0 = params(l.parameter_values());

        let actor = Net::read(&p0, "actor", Act::Relu);
        let actor_t = Net::read(&p0, "actor_target", Act::Relu);
        let critics = critic_pair(&p0, "critic");
        let critics_t = critic_pair(&p0, "critic_target");
        assert_ne!(
            actor.theta, actor_t.theta,
            "targets must differ from online nets"
        );

        // The learner's smoothing noise: its own stream, N(0, 1) draws times 0.3, clipped.
        let noise = normal_vec(&mut stream(SEED, "td3/target_noise", 0), b.size * ACT);
        let n = b.size;
        let xs: Vec<Vec<f64>> = (0..n)
            .map(|i| input(&b.obs, &b.desired_goal, i, OBS, GOAL))
            .collect();
        let xs_next: Vec<Vec<f64>> = (0..n)
            .map(|i| input(&b.next_obs, &b.desired_goal, i, OBS, GOAL))
            .collect();
        let acts: Vec<Vec<f64>> = (0..n).map(|i| f64s(&b.action[i * ACT..][..ACT])).collect();
        let y: Vec<f64> =
            (0..n)
                .map(|i| {
                    let pi_t = actor_t.forward(&xs_next[i]);
                    let a_next: Vec<f64> = (0..ACT)
                        .map(|j| {
                            let eps = (f64::from(noise[i * ACT + j]) * 0.3).clamp(-0.4, 0.4);
                            (pi_t[j].tanh() + eps).clamp(-1.0, 1.0)
                        })
                        .collect();
                    let q_next = q(&critics_t[0], &critics_t[0].theta, &xs_next[i], &a_next)
                        .min(q(&critics_t[1], &critics_t[1].theta, &xs_next[i], &a_next));
                    f64::from(b.reward[i]) + GAMMA * (1.0 - f64::from(b.done[i])) * q_next
                })
                .collect();
        let split = critics[0].theta.len();
        let critic_loss = |theta: &[f64]| -> f64 {
            (0..2)
                .map(|c| {
                    let th = if c == 0 {
                        &theta[..split]
                    } else {
                        &theta[split..]
                    };
                    let e: Vec<f64> = (0..n)
                        .map(|i| q(&critics[c], th, &xs[i], &acts[i]) - y[i])
                        .collect();
                    weighted_mse(&e, &b.weights)
                })
                .sum()
        };
        let theta_c: Vec<f64> = [critics[0].theta.clone(), critics[1].theta.clone()].concat();

        let out = l.update(&b).unwrap();
        assert_close("critic loss", out.loss, critic_loss(&theta_c), 1e-5);
        for i in 0..n {
            let want = (q(&critics[0], &critics[0].theta, &xs[i], &acts[i]) - y[i]).abs();
            assert_close("|Q_1 - y|", f64::from(out.td_errors[i]), want, 1e-5);
        }

        let p1 = params(l.parameter_values());
        let c1 = [
            Net::read(&p1, "critic0", Act::Relu),
            Net::read(&p1, "critic1", Act::Relu),
        ];
        let after_c: Vec<f64> = [c1[0].theta.clone(), c1[1].theta.clone()].concat();
        assert_sgd_step(
            "critics",
            &theta_c,
            &after_c,
            &fd_grad(critic_loss, &theta_c),
            SGD_RATE,
        );

        // The actor ascends Q_1 of the critic as updated just before.
        let actor_loss = |theta: &[f64]| -> f64 {
            -(0..n)
                .map(|i| {
                    let a: Vec<f64> = actor
                        .forward_with(theta, &xs[i])
                        .iter()
                        .map(|v| v.tanh())
                        .collect();
                    q(&c1[0], &c1[0].theta, &xs[i], &a)
                })
                .sum::<f64>()
                / n as f64
        };
        let actor1 = Net::read(&p1, "actor", Act::Relu);
        assert_sgd_step(
            "actor",
            &actor.theta,
            &actor1.theta,
            &fd_grad(actor_loss, &actor.theta),
            SGD_RATE,
        );

        // Polyak: target <- target + tau (online - target), with the updated online nets.
        for (target, online, before) in [
            ("actor_target", "actor", &actor_t),
            ("critic_target0", "critic0", &critics_t[0]),
            ("critic_target1", "critic1", &critics_t[1]),
        ] {
            let t1 = Net::read(&p1, target, Act::Relu);
            let o1 = Net::read(&p1, online, Act::Relu);
            for k in 0..t1.theta.len() {
                let want = before.theta[k] + 0.3 * (o1.theta[k] - before.theta[k]);
                assert!((t1.theta[k] - want).abs() < 1e-6, "{target}[{k}]");
            }
        }
    }
}

fn sac_config() -> SacConfig {
    SacConfig {
        lr: SGD_RATE * HUGE_EPS,
        adam_eps: HUGE_EPS,
        gamma: GAMMA,
        tau: 0.3,
        batch_size: 6,
        net_arch: vec![6, 5],
        ent_coef_init: 0.4,
        ..SacConfig::default()
    }
}

/// (tanh(u), log pi(tanh(u))) with u = mean + std z, in f64: the Gaussian density of u minus
/// sum log(1 - tanh(u)^2) = -2 log cosh(u).
fn squashed(out: &[f64], z: &[f64], log_std_min: f64, log_std_max: f64) -> (Vec<f64>, f64) {
    let a = z.len();
    let mut action = Vec::with_capacity(a);
    let mut log_p = 0.0;
    for j in 0..a {
        let mean = out[j];
        let log_std = out[a + j].clamp(log_std_min, log_std_max);
        let u = mean + log_std.exp() * z[j];
        log_p += -0.5 * z[j] * z[j] - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln()
            + 2.0 * u.cosh().ln();
        action.push(u.tanh());
    }
    (action, log_p)
}

/// SB3's order: (1) a ~ pi(s); (2) log alpha descends -log alpha mean(log pi + target
/// entropy); (3) y = r + gamma (1 - done) (min_i Q'_i(s', a') - alpha log pi(a'|s')), critic
/// loss 0.5 sum_i mean w (Q_i - y)^2; (4) actor loss mean(alpha log pi - min_i Q_i) through the
/// updated critics, with the alpha of before its step.
#[test]
fn sac_update_equals_the_f64_formulas_and_steps_along_their_gradients() {
    for weighted in [false, true] {
        let b = hand_batch(weighted);
        let cfg = sac_config();
        let (lo, hi) = (cfg.log_std_min, cfg.log_std_max);
        let mut l = Sac::new(cfg, OBS, GOAL, ACT, SEED).unwrap();
        let mut ck = Checkpoint::new();
        l.save(&mut ck, "p");
        perturb(&mut ck, "p/networks", "_target", 0.15);
        l.load(&ck, "p").unwrap();
        let p0 = params(l.parameter_values());
        let actor = Net::read(&p0, "actor", Act::Relu);
        let critics = critic_pair(&p0, "critic");
        let critics_t = critic_pair(&p0, "critic_target");
        let log_alpha = f64::from(p0["log_alpha"][0]);
        let alpha = log_alpha.exp();
        assert!((alpha - 0.4).abs() < 1e-6);
        let target_entropy = -(ACT as f64);

        // The learner's draws: its own stream, B x A for a ~ pi(s), then B x A for a' ~ pi(s').
        let mut rng = stream(SEED, "sac/update", 0);
        let z_pi = f64s(&normal_vec(&mut rng, b.size * ACT));
        let z_next = f64s(&normal_vec(&mut rng, b.size * ACT));
        let n = b.size;
        let xs: Vec<Vec<f64>> = (0..n)
            .map(|i| input(&b.obs, &b.desired_goal, i, OBS, GOAL))
            .collect();
        let xs_next: Vec<Vec<f64>> = (0..n)
            .map(|i| input(&b.next_obs, &b.desired_goal, i, OBS, GOAL))
            .collect();
        let acts: Vec<Vec<f64>> = (0..n).map(|i| f64s(&b.action[i * ACT..][..ACT])).collect();
        let pi_at = |theta: &[f64], i: usize| {
            squashed(
                &actor.forward_with(theta, &xs[i]),
                &z_pi[i * ACT..][..ACT],
                lo,
                hi,
            )
        };
        let min_q = |nets: &[Net; 2], x: &[f64], a: &[f64]| {
            q(&nets[0], &nets[0].theta, x, a).min(q(&nets[1], &nets[1].theta, x, a))
        };
        let y: Vec<f64> = (0..n)
            .map(|i| {
                let (a_next, log_next) = squashed(
                    &actor.forward(&xs_next[i]),
                    &z_next[i * ACT..][..ACT],
                    lo,
                    hi,
                );
                let soft = min_q(&critics_t, &xs_next[i], &a_next) - alpha * log_next;
                f64::from(b.reward[i]) + GAMMA * (1.0 - f64::from(b.done[i])) * soft
            })
            .collect();
        let split = critics[0].theta.len();
        let critic_loss = |theta: &[f64]| -> f64 {
            0.5 * (0..2)
                .map(|c| {
                    let th = if c == 0 {
                        &theta[..split]
                    } else {
                        &theta[split..]
                    };
                    let e: Vec<f64> = (0..n)
                        .map(|i| q(&critics[c], th, &xs[i], &acts[i]) - y[i])
                        .collect();
                    weighted_mse(&e, &b.weights)
                })
                .sum::<f64>()
        };
        let theta_c: Vec<f64> = [critics[0].theta.clone(), critics[1].theta.clone()].concat();
        let mean_log_pi = (0..n).map(|i| pi_at(&actor.theta, i).1).sum::<f64>() / n as f64;

        let out = l.update(&b).unwrap();
        let info = l.last_update().unwrap();
        assert_close("critic loss", out.loss, critic_loss(&theta_c), 1e-5);
        assert_close("reported critic loss", info.critic_loss, out.loss, 0.0);
        assert_close("alpha used", info.ent_coef, alpha, 1e-6);
        for i in 0..n {
            let want = (q(&critics[0], &critics[0].theta, &xs[i], &acts[i]) - y[i]).abs();
            assert_close("|Q_1 - y|", f64::from(out.td_errors[i]), want, 1e-5);
        }

        let p1 = params(l.parameter_values());
        // (2) d/d log alpha of -(log alpha) (mean log pi + target entropy).
        let alpha_grad = -(mean_log_pi + target_entropy);
        assert_sgd_step(
            "log alpha",
            &[log_alpha],
            &[f64::from(p1["log_alpha"][0])],
            &[alpha_grad],
            SGD_RATE,
        );

        let c1 = [
            Net::read(&p1, "critic0", Act::Relu),
            Net::read(&p1, "critic1", Act::Relu),
        ];
        let after_c: Vec<f64> = [c1[0].theta.clone(), c1[1].theta.clone()].concat();
        assert_sgd_step(
            "critics",
            &theta_c,
            &after_c,
            &fd_grad(critic_loss, &theta_c),
            SGD_RATE,
        );

        let actor_loss = |theta: &[f64]| -> f64 {
            (0..n)
                .map(|i| {
                    let (a, log_p) = pi_at(theta, i);
                    alpha * log_p - min_q(&c1, &xs[i], &a)
                })
                .sum::<f64>()
                / n as f64
        };
        assert_close(
            "actor loss",
            info.actor_loss,
            actor_loss(&actor.theta),
            1e-5,
        );
        let actor1 = Net::read(&p1, "actor", Act::Relu);
        assert_sgd_step(
            "actor",
            &actor.theta,
            &actor1.theta,
            &fd_grad(actor_loss, &actor.theta),
            SGD_RATE,
        );
    }
}

/// A fixed coefficient is used as given and never moves.
#[test]
fn sac_fixed_entropy_coefficient_enters_the_target_as_given() {
    let cfg = SacConfig {
        ent_coef: AutoOr::Value(0.25),
        ..sac_config()
    };
    let mut l = Sac::new(cfg, OBS, GOAL, ACT, SEED).unwrap();
    let before = l.ent_coef();
    assert!((before - 0.25).abs() < 1e-7);
    l.update(&hand_batch(false)).unwrap();
    assert_eq!(l.last_update().unwrap().ent_coef, before);
    assert_eq!(l.ent_coef(), before);
}
