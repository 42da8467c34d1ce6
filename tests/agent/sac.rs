//! SAC's pieces: squashed actions, the learned entropy coefficient, Polyak targets,
//! checkpoints, hyperparameter checks.

use crate::baselines_support;

use baselines_support::run;

use panda_rl::agent::registry::{resolve_hyperparameters, ALGORITHMS};
use panda_rl::agent::sac::{AutoOr, Sac, SacConfig};
use panda_rl::buffer::Batch;
use panda_rl::store::checkpoint::Checkpoint;
use std::collections::HashMap;

const OBS: usize = 4;
const GOAL: usize = 2;
const ACT: usize = 2;

fn small() -> SacConfig {
    SacConfig {
        net_arch: vec![16, 16],
        batch_size: 32,
        ..SacConfig::default()
    }
}

fn batch(seed: u64, n: usize) -> Batch {
    baselines_support::uniform_batch("sac-test-batch", seed, n, (OBS, GOAL, ACT))
}

fn params(l: &Sac) -> HashMap<String, Vec<f32>> {
    l.parameter_values().into_iter().collect()
}

#[test]
fn actions_are_squashed_samples_and_greedy_is_tanh_of_the_mean() {
    let mut l = Sac::new(small(), OBS, GOAL, ACT, 2).unwrap();
    let input = [0.2f32, -0.1, 0.0, 0.3, -0.4, 0.4];
    let greedy = l.greedy_action(&input);
    assert_eq!(l.act(&input, false, 1000), greedy);
    // Before learning_starts: uniform on [-1, 1].
    let warm: Vec<f32> = (0..2000).flat_map(|_| l.act(&input, true, 0)).collect();
    let var = warm.iter().map(|&a| f64::from(a).powi(2)).sum::<f64>() / warm.len() as f64;
    assert!((var - 1.0 / 3.0).abs() < 0.03, "{var}");
    // After: samples strictly inside (-1, 1), spread around tanh(mean) (std near 1 in u at
    // init: the log-std head starts near 0).
    let samples: Vec<f32> = (0..2000).flat_map(|_| l.act(&input, true, 1000)).collect();
    assert!(samples.iter().all(|a| a.abs() < 1.0));
    let distinct = samples
        .iter()
        .filter(|&&a| (a - greedy[0]).abs() > 1e-3)
        .count();
    assert!(distinct > 1900);
    // The median of tanh(u) is tanh(median u) = tanh(mean).
    for (j, g) in greedy.iter().enumerate() {
        let mut d: Vec<f32> = samples.iter().skip(j).step_by(ACT).copied().collect();
        d.sort_by(f32::total_cmp);
        let median = d[d.len() / 2];
        assert!((median - g).abs() < 0.08, "dim {j}: {median} vs {g}");
    }
    // The greedy action draws nothing.
    let mut a = Sac::new(small(), OBS, GOAL, ACT, 5).unwrap();
    let mut b = Sac::new(small(), OBS, GOAL, ACT, 5).unwrap();
    for k in 0..30 {
        for _ in 0..k % 3 {
            let _ = a.act(&input, false, 1000);
        }
        assert_eq!(a.act(&input, true, 1000), b.act(&input, true, 1000));
    }
}

#[test]
fn learned_entropy_coefficient_moves_toward_the_target_entropy_and_a_fixed_one_stays() {
    let mut l = Sac::new(small(), OBS, GOAL, ACT, 1).unwrap();
    assert_eq!(l.target_entropy(), -(ACT as f64));
    assert_eq!(l.ent_coef(), 1.0);
    // The initial policy's entropy (std ~ 1 in u) is above -dim(A): alpha must fall, by about
    // lr per Adam step in log space (Adam's step is ~lr for gradients of a steady size).
    let mut prev = l.ent_coef();
    for i in 0..20 {
        l.update(&batch(i, 32)).unwrap();
        let used = l.last_update().unwrap().ent_coef;
        assert_eq!(used, prev, "an update uses alpha from before its own step");
        let now = l.ent_coef();
        assert!(now < prev, "step {i}: alpha {now} did not fall from {prev}");
        assert!(
            now.ln() >= prev.ln() - 3e-4 * 1.5,
            "step {i}: log alpha moved by more than 1.5 lr"
        );
        prev = now;
    }
    let fixed = SacConfig {
        ent_coef: AutoOr::Value(0.2),
        ..small()
    };
    let mut f = Sac::new(fixed, OBS, GOAL, ACT, 1).unwrap();
    for i in 0..5 {
        f.update(&batch(i, 32)).unwrap();
    }
    assert!((f.ent_coef() - 0.2).abs() < 1e-7);
}

#[test]
fn critic_targets_move_by_exactly_tau_after_every_update() {
    let mut l = Sac::new(small(), OBS, GOAL, ACT, 3).unwrap();
    let tau = 0.005;
    for step in 0..3 {
        let before = params(&l);
        l.update(&batch(40 + step, 32)).unwrap();
        let after = params(&l);
        for (name, v) in &after {
            let Some(rest) = name.strip_prefix("critic_target") else {
                assert_ne!(*v, before[name], "{name} did not change");
                continue;
            };
            let online = &after[&format!("critic{rest}")];
            for ((&t, &b), &s) in v.iter().zip(&before[name]).zip(online) {
                let want = f64::from(b) + tau * (f64::from(s) - f64::from(b));
                assert!(
                    (f64::from(t) - want).abs() <= 2e-7 * f64::from(b.abs()).max(1e-3),
                    "{name}: {t} vs {want}"
                );
            }
        }
    }
}

#[test]
fn checkpoint_round_trip_continues_identically() {
    let mut a = Sac::new(small(), OBS, GOAL, ACT, 4).unwrap();
    for i in 0..4 {
        a.update(&batch(10 + i, 32)).unwrap();
    }
    let input = [0.0f32, 0.1, 0.2, 0.3, 0.4, 0.5];
    let mut ck = Checkpoint::new();
    a.save(&mut ck, "agent.learner");
    let ck = Checkpoint::from_bytes(&ck.to_bytes(), "test").unwrap();
    let mut b = Sac::new(small(), OBS, GOAL, ACT, 77).unwrap();
    b.load(&ck, "agent.learner").unwrap();
    assert_eq!(params(&a), params(&b));
    assert_eq!(a.ent_coef(), b.ent_coef());
    for i in 0..4 {
        let (ua, ub) = (
            a.update(&batch(30 + i, 32)).unwrap(),
            b.update(&batch(30 + i, 32)).unwrap(),
        );
        assert_eq!((ua.loss, ua.td_errors), (ub.loss, ub.td_errors));
        assert_eq!(a.act(&input, true, 1000), b.act(&input, true, 1000));
    }
    assert_eq!(params(&a), params(&b));
    let mut c = Sac::new(small(), OBS, GOAL, 3, 0).unwrap();
    let e = c.load(&ck, "agent.learner").unwrap_err().to_string();
    assert!(e.contains("(obs, goal, action)"), "{e}");
}

#[test]
fn hyperparameters_resolve_with_every_default_and_bad_values_name_their_key() {
    assert!(ALGORITHMS.contains(&"sac"));
    let r = resolve_hyperparameters("sac", &serde_yaml::Value::Null, run(100)).unwrap();
    assert_eq!(r["lr"].as_f64(), Some(3e-4));
    assert_eq!(r["ent_coef"].as_str(), Some("auto"));
    assert_eq!(r["target_entropy"].as_str(), Some("auto"));
    assert_eq!(r["ent_coef_init"].as_f64(), Some(1.0));
    assert_eq!(r["log_std_min"].as_f64(), Some(-20.0));
    assert_eq!(r["log_std_max"].as_f64(), Some(2.0));
    assert_eq!(r["n_critics"].as_u64(), Some(2));
    assert_eq!(r["buffer"]["capacity"].as_u64(), Some(1_000_000));
    // The SB3 tanh correction is written only when asked for (older run.yaml files unchanged).
    assert!(r.get("squash_correction").is_none(), "{r:?}");
    let v: serde_yaml::Value = serde_yaml::from_str("{squash_correction: sb3}").unwrap();
    let r = resolve_hyperparameters("sac", &v, run(100)).unwrap();
    assert_eq!(r["squash_correction"].as_str(), Some("sb3"));
    let v: serde_yaml::Value = serde_yaml::from_str("{ent_coef: 0.1, target_entropy: -3}").unwrap();
    let r = resolve_hyperparameters("sac", &v, run(100)).unwrap();
    assert_eq!(r["ent_coef"].as_f64(), Some(0.1));
    assert_eq!(r["target_entropy"].as_f64(), Some(-3.0));
    for (yaml, key) in [
        ("{ent_coef: -1}", "hyperparameters.ent_coef"),
        ("{ent_coef_init: 0}", "hyperparameters.ent_coef_init"),
        ("{log_std_min: 3}", "hyperparameters.log_std_max"),
        (
            "{target_update_interval: 0}",
            "hyperparameters.target_update_interval",
        ),
        ("{batch_size: 0}", "hyperparameters.batch_size"),
        ("{tau: 0}", "hyperparameters.tau"),
        ("{ent_coef: automatic}", "hyperparameters.ent_coef"),
        (
            "{squash_correction: sb4}",
            "hyperparameters.squash_correction",
        ),
    ] {
        let v: serde_yaml::Value = serde_yaml::from_str(yaml).unwrap();
        let e = resolve_hyperparameters("sac", &v, run(100)).unwrap_err();
        assert_eq!(e.key(), key, "{yaml}: {}", e.message());
    }
}
