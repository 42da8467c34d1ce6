//! PPO's pieces: rollouts across episode boundaries (truncation bootstraps, success does not),
//! the update when a rollout is full, evaluation that leaves the rollout alone, checkpoints in
//! the middle of a rollout, orthogonal init, hyperparameter checks.

use crate::baselines_support;

use baselines_support::run;

use panda_rl::agent::ppo::{Ppo, PpoConfig};
use panda_rl::agent::registry::{build, resolve_hyperparameters};
use panda_rl::agent::{Agent, BuildContext, Dims, Transition};
use panda_rl::env::{GoalObs, GoalSpace};
use panda_rl::rng::{stream, Rng};
use panda_rl::store::checkpoint::Checkpoint;
use rand::Rng as _;
use std::f64::consts::PI;

const DIMS: Dims = Dims {
    obs: 4,
    goal: 2,
    action: 2,
};

fn small(n_steps: usize, normalize: bool) -> PpoConfig {
    let mut c = PpoConfig {
        n_steps,
        batch_size: 3,
        n_epochs: 2,
        pi_net: vec![16, 16],
        vf_net: vec![16, 16],
        ..PpoConfig::default()
    };
    c.normalize.enabled = normalize;
    c
}

fn obs(rng: &mut Rng) -> GoalObs {
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.gen_range(-0.5f32..0.5)).collect() };
    let observation = v(4);
    let achieved_goal = observation[..2].to_vec();
    GoalObs {
        observation,
        achieved_goal,
        desired_goal: v(2),
    }
}

/// Feeds one training step: act(explore), then observe with the given end flags.
fn step(
    agent: &mut dyn Agent,
    o: &GoalObs,
    next: &GoalObs,
    reward: f32,
    terminated: bool,
    truncated: bool,
) -> (Vec<f32>, panda_rl::agent::UpdateStats) {
    let a = agent.act(o, true);
    let stats = agent
        .observe(&Transition {
            obs: o,
            action: &a,
            reward,
            next_obs: next,
            terminated,
            truncated,
        })
        .unwrap();
    (a, stats)
}

#[test]
fn rollouts_cross_episodes_bootstrap_truncation_but_not_success() {
    let mut p = Ppo::new(small(6, false), DIMS, 0).unwrap();
    let mut rng = stream(1, "ppo-test-obs", 0);
    let o: Vec<GoalObs> = (0..8).map(|_| obs(&mut rng)).collect();
    // Episode A: o0 -> o1 -> o2 (time limit). Episode B: o3 -> o4 -> o5 (success).
    // Episode C: o6 -> o7, still running when we look.
    let plan = [
        (0, 1, 0.0, false, false),
        (1, 2, 0.0, false, true),
        (3, 4, 0.0, false, false),
        (4, 5, 1.0, true, false),
        (6, 7, 0.0, false, false),
    ];
    let mut actions = Vec::new();
    for &(from, to, r, term, trunc) in &plan {
        let (a, stats) = step(&mut p, &o[from], &o[to], r, term, trunc);
        assert_eq!(stats.gradient_steps, 0);
        actions.push(a);
    }
    let r = p.rollout().clone();
    assert_eq!(r.len(), 5);
    assert_eq!(r.episode_ends, vec![false, true, false, true, false]);
    assert_eq!(r.rewards, vec![0.0, 0.0, 0.0, 1.0, 0.0]);
    for (t, &(from, _, _, _, _)) in plan.iter().enumerate() {
        assert_eq!(r.values[t], p.value_of(&o[from]), "V(s_{t})");
    }
    assert_eq!(
        r.next_values[0], r.values[1],
        "mid-episode: the next step's value"
    );
    assert_eq!(r.next_values[1], p.value_of(&o[2]), "truncation bootstraps");
    assert_ne!(r.next_values[1], 0.0);
    assert_eq!(r.next_values[2], r.values[3]);
    assert_eq!(r.next_values[3], 0.0, "success is terminal");
    assert_eq!(
        r.next_values[4],
        p.value_of(&o[7]),
        "the rollout's end bootstraps"
    );
    // Stored samples are unclipped; the env got them clipped; log-probs are N(a; mean, 1).
    let std = p.std();
    assert_eq!(std, vec![1.0, 1.0]);
    for (t, &(from, _, _, _, _)) in plan.iter().enumerate() {
        let raw = &r.actions[2 * t..2 * t + 2];
        let mean = p.act(&o[from], false);
        let clipped: Vec<f32> = raw.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
        assert_eq!(actions[t], clipped);
        let want: f64 = raw
            .iter()
            .zip(&mean)
            .map(|(&x, &m)| -0.5 * f64::from(x - m).powi(2) - 0.5 * (2.0 * PI).ln())
            .sum();
        assert!((f64::from(r.log_probs[t]) - want).abs() < 1e-5);
    }
    assert!(
        r.actions.iter().any(|x| x.abs() > 1.0),
        "no sample beyond the bound to check clipping with"
    );
    // The sixth transition fills the rollout: 2 epochs x 2 minibatches of 3.
    let before = p.parameter_values();
    let (_, stats) = step(&mut p, &o[7], &o[0], 0.0, false, false);
    assert_eq!(stats.gradient_steps, 4);
    assert_eq!(stats.loss_count, 4);
    assert!(stats.mean_loss().is_finite());
    assert!(p.rollout().is_empty());
    assert_eq!((p.rollouts(), p.gradient_steps(), p.env_steps()), (1, 4, 6));
    assert_ne!(before, p.parameter_values());
    assert!(p
        .observe(&Transition {
            obs: &o[0],
            action: &[0.0, 0.0],
            reward: 0.0,
            next_obs: &o[1],
            terminated: false,
            truncated: false,
        })
        .unwrap_err()
        .to_string()
        .contains("without a preceding act"));
}

/// Runs `steps` training steps over episodes of 7 steps (every third ends in success) with
/// observations from a fixed stream; `evaluate` greedy acts happen after every observe.
fn drive(p: &mut Ppo, steps: usize, evaluate: bool, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = stream(seed, "ppo-drive", 0);
    let mut probe = stream(seed, "ppo-probe", 0);
    let mut actions = Vec::new();
    let mut o = obs(&mut rng);
    for t in 0..steps {
        let next = obs(&mut rng);
        let end = t % 7 == 6;
        let success = end && (t / 7) % 3 == 2;
        let (a, _) = step(p, &o, &next, success as u8 as f32, success, end && !success);
        actions.push(a);
        if evaluate {
            for _ in 0..3 {
                let q = obs(&mut probe);
                let g = p.act(&q, false);
                assert_eq!(g, p.act(&q, false), "greedy acting is deterministic");
            }
        }
        o = if end { obs(&mut rng) } else { next };
    }
    actions
}

#[test]
fn evaluation_between_steps_leaves_the_rollout_untouched() {
    let mut a = Ppo::new(small(10, true), DIMS, 3).unwrap();
    let mut b = Ppo::new(small(10, true), DIMS, 3).unwrap();
    let acts_a = drive(&mut a, 37, true, 0);
    let acts_b = drive(&mut b, 37, false, 0);
    assert_eq!(acts_a, acts_b);
    assert_eq!(a.rollouts(), 3);
    assert_eq!(a.rollout(), b.rollout());
    assert_eq!(a.parameter_values(), b.parameter_values());
}

#[test]
fn a_checkpoint_in_the_middle_of_a_rollout_resumes_exactly() {
    for normalize in [false, true] {
        let mut a = Ppo::new(small(8, normalize), DIMS, 5).unwrap();
        drive(&mut a, 13, false, 1);
        assert_eq!(
            a.rollout().len(),
            5,
            "one update done, 5 steps into the next"
        );
        // Save between act and observe too: the pending step is part of the state.
        let mut rng = stream(9, "ppo-after", 0);
        let (o, next) = (obs(&mut rng), obs(&mut rng));
        let act_a = a.act(&o, true);
        let mut ck = Checkpoint::new();
        a.save(&mut ck);
        let ck = Checkpoint::from_bytes(&ck.to_bytes(), "test").unwrap();
        let mut b = Ppo::new(small(8, normalize), DIMS, 1234).unwrap();
        b.load(&ck).unwrap();
        assert_eq!(a.rollout(), b.rollout());
        assert_eq!(a.parameter_values(), b.parameter_values());
        for p in [&mut a, &mut b] {
            p.observe(&Transition {
                obs: &o,
                action: &act_a,
                reward: 0.0,
                next_obs: &next,
                terminated: false,
                truncated: true,
            })
            .unwrap();
        }
        assert_eq!(drive(&mut a, 30, false, 2), drive(&mut b, 30, false, 2));
        assert_eq!(a.rollouts(), 5);
        assert_eq!(a.rollout(), b.rollout());
        assert_eq!(a.parameter_values(), b.parameter_values());
        assert_eq!(a.exploration(), b.exploration());
    }
    // Another architecture, or normalisation switched, is refused.
    let mut a = Ppo::new(small(8, false), DIMS, 5).unwrap();
    let mut ck = Checkpoint::new();
    a.save(&mut ck);
    for other in [
        PpoConfig {
            pi_net: vec![8],
            ..small(8, false)
        },
        small(8, true),
    ] {
        let mut c = Ppo::new(other, DIMS, 0).unwrap();
        let e = c.load(&ck).unwrap_err().to_string();
        assert!(
            e.contains("agent.ppo/state") && e.contains("written for"),
            "{e}"
        );
    }
    drive(&mut a, 3, false, 0);
}

#[test]
fn networks_start_orthogonal_with_zero_biases_and_unit_std() {
    let p = Ppo::new(PpoConfig::default(), DIMS, 0).unwrap();
    let params: std::collections::HashMap<_, _> = p.parameter_values().into_iter().collect();
    let gram = |name: &str, rows: usize, cols: usize| {
        let m = nalgebra::DMatrix::from_row_slice(rows, cols, &params[name]).map(f64::from);
        if rows >= cols {
            m.transpose() * &m
        } else {
            &m * m.transpose()
        }
    };
    for (name, rows, cols, gain) in [
        ("pi/0/weight", 64, 6, 2f64.sqrt()),
        ("pi/1/weight", 64, 64, 2f64.sqrt()),
        ("pi/2/weight", 2, 64, 0.01),
        ("vf/0/weight", 64, 6, 2f64.sqrt()),
        ("vf/2/weight", 1, 64, 1.0),
    ] {
        let g = gram(name, rows, cols);
        let k = rows.min(cols);
        let off = (&g - nalgebra::DMatrix::identity(k, k) * (gain * gain))
            .abs()
            .max();
        assert!(off < 1e-5 * gain * gain, "{name}: {off}");
    }
    for (name, v) in &params {
        if name.ends_with("bias") || name == "log_std" {
            assert!(v.iter().all(|&x| x == 0.0), "{name}");
        }
    }
    assert_eq!(p.exploration(), 1.0);
}

#[test]
fn hyperparameters_resolve_with_every_default_and_bad_values_name_their_key() {
    let r = resolve_hyperparameters("ppo", &serde_yaml::Value::Null, run(10)).unwrap();
    assert_eq!(r["lr"].as_f64(), Some(3e-4));
    assert_eq!(r["n_steps"].as_u64(), Some(2048));
    assert_eq!(r["batch_size"].as_u64(), Some(64));
    assert_eq!(r["n_epochs"].as_u64(), Some(10));
    assert_eq!(r["gae_lambda"].as_f64(), Some(0.95));
    assert_eq!(r["clip_range"].as_f64(), Some(0.2));
    assert!(r["clip_range_vf"].is_null());
    assert_eq!(r["max_grad_norm"].as_f64(), Some(0.5));
    assert_eq!(r["vf_coef"].as_f64(), Some(0.5));
    assert_eq!(r["ent_coef"].as_f64(), Some(0.0));
    assert_eq!(r["activation"].as_str(), Some("tanh"));
    assert_eq!(r["adam_eps"].as_f64(), Some(1e-5));
    assert_eq!(r["normalize"]["enabled"].as_bool(), Some(false));
    for (yaml, key) in [
        ("{batch_size: 4096}", "hyperparameters.batch_size"),
        ("{batch_size: 1}", "hyperparameters.batch_size"),
        ("{n_steps: 0}", "hyperparameters.n_steps"),
        ("{n_epochs: 0}", "hyperparameters.n_epochs"),
        ("{gae_lambda: 1.5}", "hyperparameters.gae_lambda"),
        ("{clip_range: 0}", "hyperparameters.clip_range"),
        ("{clip_range_vf: -1}", "hyperparameters.clip_range_vf"),
        ("{max_grad_norm: 0}", "hyperparameters.max_grad_norm"),
        ("{vf_net: [0]}", "hyperparameters.vf_net"),
        ("{normalize: {clip: -1}}", "hyperparameters.normalize.clip"),
        ("{buffer: {capacity: 10}}", "hyperparameters.buffer"),
        ("{activation: sigmoid}", "hyperparameters.activation"),
    ] {
        let v: serde_yaml::Value = serde_yaml::from_str(yaml).unwrap();
        let e = resolve_hyperparameters("ppo", &v, run(10)).unwrap_err();
        assert_eq!(e.key(), key, "{yaml}: {}", e.message());
    }
    let v: serde_yaml::Value =
        serde_yaml::from_str("{batch_size: 1, normalize_advantage: false}").unwrap();
    resolve_hyperparameters("ppo", &v, run(10)).unwrap();
    // Built through the registry like the run loop does.
    let ctx = BuildContext {
        dims: DIMS,
        goal_space: GoalSpace::new(2, 0.05),
        seed: 0,
        episodes: 10,
        max_steps: 50,
    };
    let mut agent = build("ppo", &serde_yaml::Value::Null, &ctx).unwrap();
    let mut rng = stream(0, "b", 0);
    let a = agent.act(&obs(&mut rng), true);
    assert!(a.iter().all(|x| x.abs() <= 1.0));
}
