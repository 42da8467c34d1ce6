//! TD3's pieces: target policy smoothing, exploration, delayed actor and target updates,
//! checkpoints, hyperparameter checks.

use crate::baselines_support;

use baselines_support::run;

use panda_rl::agent::registry::{resolve_hyperparameters, ALGORITHMS};
use panda_rl::agent::td3::{Td3, Td3Config};
use panda_rl::buffer::Batch;
use panda_rl::store::checkpoint::Checkpoint;
use std::collections::HashMap;
use tch::Tensor;

const OBS: usize = 4;
const GOAL: usize = 2;
const ACT: usize = 2;

fn small() -> Td3Config {
    Td3Config {
        net_arch: vec![16, 16],
        batch_size: 32,
        ..Td3Config::default()
    }
}

fn batch(seed: u64, n: usize) -> Batch {
    baselines_support::uniform_batch("td3-test-batch", seed, n, (OBS, GOAL, ACT))
}

fn params(l: &Td3) -> HashMap<String, Vec<f32>> {
    l.parameter_values().into_iter().collect()
}

#[test]
fn target_smoothing_noise_is_clipped() {
    let mut l = Td3::new(
        Td3Config {
            target_policy_noise: 1.0,
            ..small()
        },
        OBS,
        GOAL,
        ACT,
        0,
    )
    .unwrap();
    let noise = panda_rl::agent::nn::nets::to_vec(&l.smoothing_noise(5000));
    assert_eq!(noise.len(), 5000 * ACT);
    assert!(
        noise.iter().all(|x| x.abs() <= 0.5),
        "noise beyond the clip"
    );
    // P(|z| > 0.5) = 0.617 for z ~ N(0, 1): most draws sit exactly at the clip.
    let at_clip = noise.iter().filter(|x| x.abs() == 0.5).count() as f64 / noise.len() as f64;
    assert!((at_clip - 0.617).abs() < 0.02, "{at_clip}");

    // Defaults (0.2 clipped at 0.5): P(|z| > 2.5) = 0.0124.
    let mut d = Td3::new(small(), OBS, GOAL, ACT, 0).unwrap();
    let noise = panda_rl::agent::nn::nets::to_vec(&d.smoothing_noise(20_000));
    assert!(noise.iter().all(|x| x.abs() <= 0.5));
    let at_clip = noise.iter().filter(|x| x.abs() == 0.5).count() as f64 / noise.len() as f64;
    assert!((at_clip - 0.0124).abs() < 0.003, "{at_clip}");

    // Smoothed target actions: within [-1, 1] and within the clip of pi'(s') (the target
    // actor equals the actor before any update).
    let b = batch(1, 64);
    let x: Vec<f32> = (0..64)
        .flat_map(|i| {
            let mut r = b.next_obs[i * OBS..(i + 1) * OBS].to_vec();
            r.extend_from_slice(&b.desired_goal[i * GOAL..(i + 1) * GOAL]);
            r
        })
        .collect();
    let xt = Tensor::of_slice(&x).reshape(&[64, (OBS + GOAL) as i64]);
    let a = panda_rl::agent::nn::nets::to_vec(&l.target_actions(&xt));
    for i in 0..64 {
        let pi = l.greedy_action(&x[i * 6..(i + 1) * 6]);
        for j in 0..ACT {
            let got = a[i * ACT + j];
            assert!((-1.0..=1.0).contains(&got));
            assert!((got - pi[j]).abs() <= 0.5 + 1e-6, "{got} vs pi' {}", pi[j]);
        }
    }
}

#[test]
fn warm_up_is_uniform_then_gaussian_noise_around_the_greedy_action() {
    let cfg = Td3Config {
        learning_starts: 100,
        ..small()
    };
    let mut l = Td3::new(cfg, OBS, GOAL, ACT, 3).unwrap();
    let input = [0.1f32, -0.2, 0.0, 0.05, 0.3, -0.3];
    let greedy = l.greedy_action(&input);
    assert!(greedy.iter().all(|a| a.abs() < 1.0));
    // Warm-up: uniform on [-1, 1], independent of the policy.
    let warm: Vec<f32> = (0..2000).flat_map(|_| l.act(&input, true, 99)).collect();
    assert!(warm.iter().all(|a| a.abs() <= 1.0));
    let mean = warm.iter().map(|&a| f64::from(a)).sum::<f64>() / warm.len() as f64;
    let var = warm.iter().map(|&a| f64::from(a).powi(2)).sum::<f64>() / warm.len() as f64;
    assert!(
        mean.abs() < 0.04 && (var - 1.0 / 3.0).abs() < 0.03,
        "{mean} {var}"
    );
    assert!((l.exploration_value(99) - 1.0).abs() < 1e-12);
    // After: greedy + N(0, 0.1^2).
    let n = 4000;
    let noisy: Vec<f32> = (0..n).flat_map(|_| l.act(&input, true, 100)).collect();
    for j in 0..ACT {
        let d: Vec<f64> = (0..n)
            .map(|i| f64::from(noisy[i * ACT + j] - greedy[j]))
            .collect();
        let m = d.iter().sum::<f64>() / n as f64;
        let s = (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(
            m.abs() < 0.01 && (s - 0.1).abs() < 0.01,
            "dim {j}: mean {m}, std {s}"
        );
    }
    assert_eq!(l.exploration_value(100), 0.1);
    // Greedy acting draws nothing: interleaving it does not change the exploring sequence.
    let mut a = Td3::new(small(), OBS, GOAL, ACT, 8).unwrap();
    let mut b = Td3::new(small(), OBS, GOAL, ACT, 8).unwrap();
    for k in 0..50 {
        for _ in 0..k % 3 {
            assert_eq!(a.act(&input, false, 1000), greedy_of(&a, &input));
        }
        assert_eq!(a.act(&input, true, 1000), b.act(&input, true, 1000));
    }
}

fn greedy_of(l: &Td3, input: &[f32]) -> Vec<f32> {
    l.greedy_action(input)
}

#[test]
fn actor_and_targets_update_every_policy_delay_steps_by_exactly_tau() {
    let mut l = Td3::new(small(), OBS, GOAL, ACT, 1).unwrap();
    let p0 = params(&l);
    l.update(&batch(2, 32)).unwrap();
    let p1 = params(&l);
    for (name, v) in &p1 {
        let changed = *v != p0[name];
        let expect_change = name.starts_with("critic") && !name.starts_with("critic_target");
        assert_eq!(changed, expect_change, "{name} after the first update");
    }
    l.update(&batch(3, 32)).unwrap();
    let p2 = params(&l);
    let tau = 0.005;
    for (name, v) in &p2 {
        let online = if let Some(rest) = name.strip_prefix("actor_target") {
            format!("actor{rest}")
        } else if let Some(rest) = name.strip_prefix("critic_target") {
            format!("critic{rest}")
        } else {
            assert_ne!(*v, p1[name], "{name} did not move in the second update");
            continue;
        };
        // target <- target + tau (online - target), with the freshly updated online net.
        for ((&t, &before), &src) in v.iter().zip(&p1[name]).zip(&p2[&online]) {
            let want = f64::from(before) + tau * (f64::from(src) - f64::from(before));
            assert!(
                (f64::from(t) - want).abs() <= 2e-7 * f64::from(before.abs()).max(1e-3),
                "{name}: {t} vs {want}"
            );
        }
    }
    assert_eq!(l.updates(), 2);
}

#[test]
fn checkpoint_round_trip_continues_identically() {
    let mut a = Td3::new(small(), OBS, GOAL, ACT, 4).unwrap();
    for i in 0..5 {
        a.update(&batch(10 + i, 32)).unwrap();
    }
    let input = [0.0f32, 0.1, 0.2, 0.3, 0.4, 0.5];
    let _ = a.act(&input, true, 1000);
    let mut ck = Checkpoint::new();
    a.save(&mut ck, "agent.learner");
    let ck = Checkpoint::from_bytes(&ck.to_bytes(), "test").unwrap();
    let mut b = Td3::new(small(), OBS, GOAL, ACT, 99).unwrap();
    b.load(&ck, "agent.learner").unwrap();
    assert_eq!(params(&a), params(&b));
    for i in 0..5 {
        let (ua, ub) = (
            a.update(&batch(20 + i, 32)).unwrap(),
            b.update(&batch(20 + i, 32)).unwrap(),
        );
        assert_eq!(ua.loss, ub.loss);
        assert_eq!(ua.td_errors, ub.td_errors);
        assert_eq!(a.act(&input, true, 1000), b.act(&input, true, 1000));
    }
    assert_eq!(params(&a), params(&b));

    // Another architecture is refused and leaves the learner as it was.
    let mut c = Td3::new(
        Td3Config {
            net_arch: vec![8],
            ..small()
        },
        OBS,
        GOAL,
        ACT,
        0,
    )
    .unwrap();
    let before = c.parameter_values();
    let e = c.load(&ck, "agent.learner").unwrap_err().to_string();
    assert!(
        e.contains("agent.learner/learner") && e.contains("net_arch"),
        "{e}"
    );
    assert_eq!(before, c.parameter_values());
}

#[test]
fn hyperparameters_resolve_with_every_default_and_bad_values_name_their_key() {
    assert!(ALGORITHMS.contains(&"td3"));
    let r = resolve_hyperparameters("td3", &serde_yaml::Value::Null, run(100)).unwrap();
    let get = |k: &str| {
        r.get(k)
            .unwrap_or_else(|| panic!("{k} missing: {r:?}"))
            .clone()
    };
    assert_eq!(get("lr").as_f64(), Some(1e-3));
    assert_eq!(get("policy_delay").as_u64(), Some(2));
    assert_eq!(get("target_policy_noise").as_f64(), Some(0.2));
    assert_eq!(get("target_noise_clip").as_f64(), Some(0.5));
    assert_eq!(get("exploration_noise").as_f64(), Some(0.1));
    assert_eq!(get("learning_starts").as_u64(), Some(100));
    assert_eq!(get("batch_size").as_u64(), Some(256));
    assert_eq!(
        serde_yaml::to_string(&get("net_arch")).unwrap(),
        "- 400\n- 300\n"
    );
    assert_eq!(get("buffer")["capacity"].as_u64(), Some(1_000_000));
    assert_eq!(get("normalize")["enabled"].as_bool(), Some(false));
    // A user's capacity stays.
    let v: serde_yaml::Value = serde_yaml::from_str("{buffer: {capacity: 5000}}").unwrap();
    let r = resolve_hyperparameters("td3", &v, run(100)).unwrap();
    assert_eq!(r["buffer"]["capacity"].as_u64(), Some(5000));

    for (yaml, key) in [
        ("{policy_delay: 0}", "hyperparameters.policy_delay"),
        ("{tau: 1.5}", "hyperparameters.tau"),
        ("{gamma: 0}", "hyperparameters.gamma"),
        ("{lr: -1}", "hyperparameters.lr"),
        (
            "{target_noise_clip: -0.1}",
            "hyperparameters.target_noise_clip",
        ),
        (
            "{exploration_noise: .nan}",
            "hyperparameters.exploration_noise",
        ),
        ("{net_arch: [64, 0]}", "hyperparameters.net_arch"),
        ("{net_arch: []}", "hyperparameters.net_arch"),
        ("{n_critics: 0}", "hyperparameters.n_critics"),
        ("{train_freq: 0}", "hyperparameters.train_freq"),
        ("{buffer: {capacity: 0}}", "hyperparameters.buffer.capacity"),
        ("{normalize: {clip: 0}}", "hyperparameters.normalize.clip"),
        ("{polcy_delay: 2}", "hyperparameters.polcy_delay"),
    ] {
        let v: serde_yaml::Value = serde_yaml::from_str(yaml).unwrap();
        let e = resolve_hyperparameters("td3", &v, run(100)).unwrap_err();
        assert_eq!(e.key(), key, "{yaml}: {}", e.message());
    }
    let v: serde_yaml::Value = serde_yaml::from_str("{polcy_delay: 2}").unwrap();
    let e = resolve_hyperparameters("td3", &v, run(100)).unwrap_err();
    assert!(
        e.message().contains("unknown field `polcy_delay`"),
        "{}",
        e.message()
    );
}
