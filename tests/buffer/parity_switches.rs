//! The switches that remove differences to stable-baselines3 (issue 30): the env's reward
//! values and whether success ends the episode, a copy of the achieved goal in the
//! observation, and HER's `relabelled_done: env` (SB3 keeps the env's done on a relabelled
//! transition). Exact values, and the errors bad settings get.

use crate::buffer_support;

use buffer_support::{desired, rows, state, DIMS};
use panda_rl::buffer::{
    BufferConfig, HerConfig, HerStrategy, RelabelledDone, ReplayBuffer, Transition,
};
use panda_rl::env::oracle::Oracle;
use panda_rl::env::{Env, EnvConfig, GoalSpace, Reward};
use panda_rl::experiment::spec::RunSpec;
use panda_rl::rng;
use rand::Rng as _;

fn reach(reward: Reward, success_ends_episode: bool, max_steps: usize) -> Env {
    Env::new(&EnvConfig {
        max_steps,
        eps: Some(0.05),
        reward,
        success_ends_episode,
        ..EnvConfig::new("reach_target")
    })
    .unwrap()
}

/// (reward, success, terminated, truncated) of each step of the oracle's episode.
fn oracle_episode(env: &mut Env, seed: u64) -> Vec<(f32, bool, bool, bool)> {
    let mut oracle = Oracle::for_task("reach_target").unwrap();
    env.reset(seed).unwrap();
    let mut out = Vec::new();
    loop {
        let a = oracle.act(env);
        let s = env.step(&a).unwrap();
        out.push((s.reward, s.success, s.terminated, s.truncated));
        if s.terminated || s.truncated {
            return out;
        }
    }
}

#[test]
fn minus_one_zero_rewards_and_success_that_does_not_end_the_episode() {
    let max_steps = 120;
    for seed in [3u64, 11] {
        let default = oracle_episode(&mut reach(Reward::ZeroOne, true, max_steps), seed);
        let k = default.len();
        assert!(k < max_steps, "the oracle reaches the target (seed {seed})");
        // Default: reward 0 until the success step, which has reward 1 and terminates.
        for (i, &(r, success, terminated, truncated)) in default.iter().enumerate() {
            let last = i + 1 == k;
            assert_eq!(
                (r, success, terminated, truncated),
                (if last { 1.0 } else { 0.0 }, last, last, false)
            );
        }
        // Fetch's convention: -1 until success, 0 on success, never terminated, truncated at
        // the step limit only; the same actions, so the same first success at step k.
        let fetch = oracle_episode(&mut reach(Reward::MinusOneZero, false, max_steps), seed);
        assert_eq!(fetch.len(), max_steps);
        for (i, &(r, success, terminated, truncated)) in fetch.iter().enumerate() {
            assert_eq!(r, if success { 0.0 } else { -1.0 }, "step {i}");
            assert!(!terminated, "step {i}");
            assert_eq!(truncated, i + 1 == max_steps, "step {i}");
            if i + 1 < k {
                assert!(!success, "step {i}");
            }
        }
        assert!(fetch[k - 1].1, "first success at the same step {k}");
        // Only one of the two switches: 1/0 without termination, -1/0 with it.
        let no_end = oracle_episode(&mut reach(Reward::ZeroOne, false, max_steps), seed);
        assert_eq!(no_end.len(), max_steps);
        assert_eq!(no_end[k - 1], (1.0, true, false, false));
        let neg = oracle_episode(&mut reach(Reward::MinusOneZero, true, max_steps), seed);
        assert_eq!(neg.len(), k);
        assert_eq!(neg[k - 1], (0.0, true, true, false));
        assert!(neg[..k - 1]
            .iter()
            .all(|s| *s == (-1.0, false, false, false)));
    }
    // A success on the last allowed step without termination is a truncation.
    let mut env = reach(Reward::MinusOneZero, false, 1);
    env.reset(3).unwrap();
    let s = env.step(&[0.0; 8]).unwrap();
    assert!(s.truncated && !s.terminated);
    assert_eq!(env.compute_reward(&[0.0, 0.0, 0.0], &[0.0, 0.0, 0.04]), 0.0);
    assert_eq!(
        env.compute_reward(&[0.0, 0.0, 0.0], &[0.0, 0.0, 0.06]),
        -1.0
    );
}

#[test]
fn achieved_goal_copy_ends_the_observation() {
    let plain = reach(Reward::ZeroOne, true, 50);
    let mut env = Env::new(&EnvConfig {
        eps: Some(0.05),
        achieved_goal_in_observation: true,
        ..EnvConfig::new("reach_target")
    })
    .unwrap();
    assert_eq!(env.obs_dim(), plain.obs_dim() + 3);
    assert_eq!(
        env.info().observation_layout.last(),
        Some(&("achieved_goal_copy", 3))
    );
    let o = env.reset(5).unwrap();
    let n = plain.obs_dim();
    assert_eq!(&o.observation[n..], &o.achieved_goal[..]);
    let s = env.step(&[0.3; 8]).unwrap();
    assert_eq!(&s.obs.observation[n..], &s.obs.achieved_goal[..]);
    // Both copies: desired goal first, then the achieved goal.
    let mut both = Env::new(&EnvConfig {
        goal_in_observation: true,
        achieved_goal_in_observation: true,
        ..EnvConfig::new("reach_target")
    })
    .unwrap();
    let o = both.reset(5).unwrap();
    assert_eq!(&o.observation[n..n + 3], &o.desired_goal[..]);
    assert_eq!(&o.observation[n + 3..], &o.achieved_goal[..]);
}

/// A buffer of synthetic episodes (see `buffer_support`) under `goal_space`'s reward.
fn her_buffer(
    done: RelabelledDone,
    goal_space: GoalSpace,
    seed: u64,
) -> (ReplayBuffer, Vec<(u64, bool)>) {
    let cfg = BufferConfig {
        capacity: 4000,
        per: None,
        her: HerConfig {
            strategy: HerStrategy::Future,
            k: 4,
            relabelled_done: done,
        },
    };
    let mut buf = ReplayBuffer::new(cfg, DIMS, goal_space, rng::stream(seed, "buffer", 0)).unwrap();
    let mut r = rng::stream(seed, "episodes", 0);
    let mut log = Vec::new();
    for e in 0..40u64 {
        let len = r.gen_range(1..=30);
        let success = r.gen_bool(0.5);
        let g = desired(e, len, success);
        for s in 0..len {
            let (obs, next) = (state(e, s, g), state(e, s + 1, g));
            let last = s + 1 == len;
            buf.push(&Transition {
                obs: &obs,
                action: &[e as f32, s as f32],
                reward: goal_space.compute_reward(&next.achieved_goal, &next.desired_goal),
                next_obs: &next,
                terminated: last && success,
                truncated: last && !success,
            })
            .unwrap();
        }
        buf.end_episode();
        log.push((len, success));
    }
    (buf, log)
}

#[test]
fn her_keeps_the_env_done_or_ends_at_the_relabelled_goal() {
    for reward in [Reward::ZeroOne, Reward::MinusOneZero] {
        let gs = GoalSpace {
            reward,
            ..buffer_support::GOAL_SPACE
        };
        let hit = reward.value(true);
        for done in [RelabelledDone::Success, RelabelledDone::Env] {
            let (mut buf, log) = her_buffer(done, gs, 7);
            // (relabelled rows reaching their goal before the episode's end, those done)
            let (mut early_hits, mut early_hits_done, mut relabelled) = (0u64, 0u64, 0u64);
            for _ in 0..200 {
                for row in rows(&buf.sample(256).unwrap()) {
                    let (len, success) = log[row.episode as usize];
                    let next_achieved = [row.episode as f32, (row.step + 1) as f32];
                    let reached = gs.is_success(&next_achieved, &row.goal);
                    assert_eq!(row.reward, reward.value(reached));
                    let env_done = success && row.step + 1 == len;
                    let expected = if row.relabelled && done == RelabelledDone::Success {
                        reached
                    } else {
                        env_done
                    };
                    assert_eq!(
                        row.done,
                        if expected { 1.0 } else { 0.0 },
                        "{row:?} {done:?}"
                    );
                    if row.relabelled {
                        relabelled += 1;
                        if row.reward == hit && row.step + 1 < len {
                            early_hits += 1;
                            early_hits_done += u64::from(row.done == 1.0);
                        }
                    }
                }
            }
            assert!(relabelled > 0 && early_hits > 0);
            match done {
                // Ours: every step that reaches the relabelled goal is terminal.
                RelabelledDone::Success => assert_eq!(early_hits_done, early_hits),
                // SB3's: none before the episode's own end, so r = success bootstraps on.
                RelabelledDone::Env => assert_eq!(early_hits_done, 0),
            }
        }
    }
}

#[test]
fn n_step_windows_follow_the_relabelled_done_setting() {
    // With `env`, a relabelled window does not stop at the goal; with `success` it does.
    let gs = buffer_support::GOAL_SPACE;
    for done in [RelabelledDone::Success, RelabelledDone::Env] {
        let (mut buf, log) = her_buffer(done, gs, 9);
        let (mut batch, mut discount) = (Default::default(), Vec::new());
        buf.sample_n_step_into(256, None, 3, 0.5, &mut batch, &mut discount)
            .unwrap();
        for (i, row) in rows_n(&batch).into_iter().enumerate() {
            let (len, success) = log[row.0 as usize];
            let (step, goal_j1, relabelled, reward, d) = (row.1, row.2, row.3, row.4, row.5);
            let stop_at_goal = relabelled && done == RelabelledDone::Success;
            // Steps the window takes: up to 3, to the episode's end, to the goal if it stops.
            let mut m = 3u64.min(len - step);
            if stop_at_goal && goal_j1 > step && goal_j1 - step <= m {
                m = goal_j1 - step;
            }
            assert_eq!(discount[i], 0.5f32.powi(m as i32), "{row:?} {done:?}");
            let hits = (1..=m).filter(|k| step + k == goal_j1).count() as f32;
            let expected_reward: f32 = (1..=m)
                .map(|k| {
                    if step + k == goal_j1 {
                        0.5f32.powi(k as i32 - 1)
                    } else {
                        0.0
                    }
                })
                .sum();
            assert!(hits <= 1.0);
            assert_eq!(reward, expected_reward, "{row:?} {done:?}");
            let ends = step + m == len && success && (!relabelled || !stop_at_goal);
            let expected_done = if stop_at_goal {
                goal_j1 <= step + m
            } else {
                ends
            };
            assert_eq!(d, if expected_done { 1.0 } else { 0.0 }, "{row:?} {done:?}");
        }
    }
}

/// (episode, step, goal's state index (j + 1 for a relabelled goal, or the real goal's), relabelled,
/// reward, done) of each row of an n-step batch.
fn rows_n(b: &panda_rl::buffer::Batch) -> Vec<(u64, u64, u64, bool, f32, f32)> {
    (0..b.size)
        .map(|i| {
            let o = &b.obs[3 * i..3 * i + 3];
            let g = &b.desired_goal[2 * i..2 * i + 2];
            let j1 = if g[0] == o[0] { g[1] as u64 } else { u64::MAX };
            (
                o[0] as u64,
                o[1] as u64,
                j1,
                b.relabelled[i],
                b.reward[i],
                b.done[i],
            )
        })
        .collect()
}

fn spec_error(extra: &str) -> String {
    RunSpec::from_yaml(
        &format!("task: reach_target\nalgorithm: td3\nseed: 0\nepisodes: 5\n{extra}"),
        "x.yaml",
    )
    .unwrap_err()
    .to_string()
}

#[test]
fn bad_settings_name_the_key_and_the_valid_values() {
    let e = spec_error("reward: negative\n");
    assert!(
        e.contains("reward") && e.contains("zero_one") && e.contains("minus_one_zero"),
        "{e}"
    );
    let e = spec_error("success_ends_episode: 3\n");
    assert!(e.contains("success_ends_episode"), "{e}");
    let e =
        spec_error("hyperparameters: {buffer: {her: {strategy: future, relabelled_done: sb3}}}\n");
    assert!(
        e.contains("relabelled_done") || (e.contains("success") && e.contains("env")),
        "{e}"
    );
    assert!(e.contains("`success`") && e.contains("`env`"), "{e}");
    let e =
        spec_error("hyperparameters: {buffer: {her: {strategy: future, relabeled_done: env}}}\n");
    assert!(
        e.contains("relabeled_done") && e.contains("relabelled_done"),
        "{e}"
    );
    let e = RunSpec::from_yaml(
        "task: reach_target\nalgorithm: td3\nimplementation: sb3\nseed: 0\nepisodes: 5\n\
         achieved_goal_in_observation: true\n",
        "x.yaml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with(
            "x.yaml: achieved_goal_in_observation: is not available to implementation: sb3"
        ),
        "{e}"
    );
}

#[test]
fn defaults_are_not_written_and_switches_are() {
    let base = "task: reach_target\nalgorithm: td3\nseed: 0\nepisodes: 5\n";
    let plain = RunSpec::from_yaml(base, "x.yaml").unwrap().to_yaml();
    for key in [
        "reward:",
        "success_ends_episode",
        "achieved_goal_in_observation",
        "relabelled_done",
    ] {
        assert!(!plain.contains(key), "{key} in {plain}");
    }
    let on = RunSpec::from_yaml(
        &format!(
            "{base}reward: minus_one_zero\nsuccess_ends_episode: false\n\
             achieved_goal_in_observation: true\n\
             hyperparameters: {{buffer: {{her: {{strategy: future, relabelled_done: env}}}}}}\n"
        ),
        "x.yaml",
    )
    .unwrap();
    let yaml = on.to_yaml();
    for key in [
        "reward: minus_one_zero",
        "success_ends_episode: false",
        "achieved_goal_in_observation: true",
        "relabelled_done: env",
    ] {
        assert!(yaml.contains(key), "{key} not in {yaml}");
    }
    assert_eq!(RunSpec::from_yaml(&yaml, "y.yaml").unwrap(), on);
    let env = on.env_config();
    assert_eq!(
        (
            env.reward,
            env.success_ends_episode,
            env.achieved_goal_in_observation
        ),
        (Reward::MinusOneZero, false, true)
    );
}
