//! Input normalisation as stable-baselines3's VecNormalize, against hand computations: the
//! statistics start at mean 0, variance 1, count 1e-4; a training observation joins them
//! before it is normalised; evaluation observations never join; a truncated episode's last
//! observation (never acted on) does not join; values are clipped at 10 by default. The same
//! order for PPO and the off-policy learners.

use panda_rl::agent::nn::normalizer::NormalizeConfig;
use panda_rl::agent::nn::normalizer::Normalizer;
use panda_rl::agent::ppo::{Ppo, PpoConfig};
use panda_rl::agent::registry::build;
use panda_rl::agent::{Agent, BuildContext, Dims, Transition};
use panda_rl::env::{GoalObs, GoalSpace};
use panda_rl::store::checkpoint::Checkpoint;

const DIMS: Dims = Dims {
    obs: 3,
    goal: 2,
    action: 2,
};

/// VecNormalize's statistics of `xs` in closed form: one pseudo-observation of weight 1e-4 at
/// 0 with variance 1, then the plain sums: count n + 1e-4, mean sum x / count,
/// var = (1e-4 + sum (x - xbar)^2 + n 1e-4 xbar^2 / count) / count.
fn stats(xs: &[Vec<f64>]) -> (f64, Vec<f64>, Vec<f64>) {
    let eps = 1e-4;
    let n = xs.len() as f64;
    let count = n + eps;
    let dim = xs[0].len();
    let mut mean = vec![0.0; dim];
    let mut var = vec![0.0; dim];
    for j in 0..dim {
        let sum: f64 = xs.iter().map(|x| x[j]).sum();
        let plain = sum / n;
        let ss: f64 = xs.iter().map(|x| (x[j] - plain).powi(2)).sum();
        mean[j] = sum / count;
        var[j] = (eps + ss + n * eps * plain * plain / count) / count;
    }
    (count, mean, var)
}

fn normalised(x: &[f64], seen: &[Vec<f64>], clip: f64) -> Vec<f64> {
    let (_, mean, var) = stats(seen);
    (0..x.len())
        .map(|j| ((x[j] - mean[j]) / (var[j] + 1e-8).sqrt()).clamp(-clip, clip))
        .collect()
}

fn obs(k: usize) -> GoalObs {
    let f = k as f32;
    GoalObs {
        observation: vec![0.5 * f, 2.0 - f * f * 0.3, (f * 1.3).sin() * 4.0],
        achieved_goal: vec![0.1 * f, -0.2 * f],
        // One goal per episode (the replay buffer requires it).
        desired_goal: vec![1.25, -3.0 + (k / 4) as f32],
    }
}

fn raw(o: &GoalObs) -> Vec<f64> {
    o.observation
        .iter()
        .chain(&o.desired_goal)
        .map(|&x| f64::from(x))
        .collect()
}

fn observe(agent: &mut dyn Agent, o: &GoalObs, a: &[f32], next: &GoalObs, end: (bool, bool)) {
    agent
        .observe(&Transition {
            obs: o,
            action: a,
            reward: 0.0,
            next_obs: next,
            terminated: end.0,
            truncated: end.1,
        })
        .unwrap();
}

#[test]
fn defaults_are_vec_normalize_s() {
    assert_eq!(NormalizeConfig::default().clip, 10.0);
    assert_eq!(PpoConfig::default().normalize.clip, 10.0);
    let n = Normalizer::new(2, 10.0);
    assert_eq!(
        (n.count(), n.mean(), n.var()),
        (1e-4, &[0.0, 0.0][..], vec![1.0, 1.0])
    );
    let mut far = [1e6f32, -1e6];
    n.apply(&mut far);
    assert_eq!(far, [10.0, -10.0], "clipped at 10");
}

/// PPO records each input normalised with the statistics that already hold it.
#[test]
fn ppo_adds_each_training_observation_before_normalising_it() {
    let mut cfg = PpoConfig {
        n_steps: 100,
        pi_net: vec![4],
        vf_net: vec![4],
        ..PpoConfig::default()
    };
    cfg.normalize.enabled = true;
    let mut p = Ppo::new(cfg, DIMS, 3).unwrap();
    let (o1, o2, o3, o4, o5) = (obs(1), obs(2), obs(3), obs(4), obs(5));
    let a = p.act(&o1, true);
    // Evaluation between training steps adds nothing.
    p.act(&obs(9), false);
    observe(&mut p, &o1, &a, &o2, (false, false));
    let a = p.act(&o2, true);
    observe(&mut p, &o2, &a, &o3, (false, true)); // truncated: o3 is never acted on
    let a = p.act(&o4, true); // the next episode's first observation
    observe(&mut p, &o4, &a, &o5, (true, false));
    let rows = &p.rollout().inputs;
    let d = DIMS.obs + DIMS.goal;
    let seen = [raw(&o1), raw(&o2), raw(&o4)];
    for (t, x) in [&o1, &o2, &o4].iter().enumerate() {
        let want = normalised(&raw(x), &seen[..=t], 10.0);
        for j in 0..d {
            let got = f64::from(rows[t * d + j]);
            assert!(
                (got - want[j]).abs() < 1e-5,
                "step {t}, input {j}: {got} vs VecNormalize {}",
                want[j]
            );
        }
    }
}

fn off_policy_stats(agent: &dyn Agent, section: &str, dim: usize) -> (f64, Vec<f64>, Vec<f64>) {
    let mut ck = Checkpoint::new();
    agent.save(&mut ck);
    let mut n = Normalizer::new(dim, 10.0);
    n.load(&ck, section).unwrap();
    (n.count(), n.mean().to_vec(), n.var())
}

fn assert_stats(what: &str, got: (f64, Vec<f64>, Vec<f64>), xs: &[Vec<f64>]) {
    let (count, mean, var) = stats(xs);
    assert!(
        (got.0 - count).abs() < 1e-12,
        "{what}: count {} vs {count}",
        got.0
    );
    for j in 0..mean.len() {
        assert!((got.1[j] - mean[j]).abs() < 1e-9, "{what}: mean {j}");
        assert!((got.2[j] - var[j]).abs() < 1e-9, "{what}: var {j}");
    }
}

/// The off-policy agents: observation and desired goal statistics, each updated when a training
/// observation is acted on, before it is normalised.
#[test]
fn off_policy_agents_add_each_training_observation_before_normalising_it() {
    for algorithm in ["td3", "sac", "rbf_dqn"] {
        let ctx = BuildContext {
            dims: DIMS,
            goal_space: GoalSpace::new(2, 0.05),
            seed: 0,
            episodes: 10,
            max_steps: 50,
        };
        let hyper: serde_yaml::Value = serde_yaml::from_str(
            "{normalize: {enabled: true}, learning_starts: 1000, buffer: {capacity: 1000}}",
        )
        .unwrap();
        let mut agent = build(algorithm, &hyper, &ctx).unwrap();
        let (o1, o2) = (obs(1), obs(2));
        let obs_of = |o: &GoalObs| o.observation.iter().map(|&x| f64::from(x)).collect();
        let goal_of = |o: &GoalObs| o.desired_goal.iter().map(|&x| f64::from(x)).collect();
        let a = agent.act(&o1, true);
        // Before observe: the acted-on observation is in the statistics already.
        assert_stats(
            algorithm,
            off_policy_stats(agent.as_ref(), "agent.obs_norm", 3),
            &[obs_of(&o1)],
        );
        observe(agent.as_mut(), &o1, &a, &o2, (false, false));
        agent.act(&obs(7), false);
        agent.act(&o2, true);
        assert_stats(
            algorithm,
            off_policy_stats(agent.as_ref(), "agent.obs_norm", 3),
            &[obs_of(&o1), obs_of(&o2)],
        );
        assert_stats(
            algorithm,
            off_policy_stats(agent.as_ref(), "agent.goal_norm", 2),
            &[goal_of(&o1), goal_of(&o2)],
        );
    }
}
