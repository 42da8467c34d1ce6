//! `goal_in_observation`: the env appends a copy of the desired goal to the observation (the
//! input Reach Target had before HER-consistent observations), on every task, with nothing else
//! changed; sweeps set it per variant and run.yaml records it only when it is on.

use crate::common;

use common::*;
use panda_rl::env::{Env, EnvConfig};
use panda_rl::experiment::spec::RunSpec;
use panda_rl::experiment::sweep::Sweep;
use std::path::Path;

const TASKS: [&str; 5] = [
    "reach_target",
    "push_button",
    "toilet_seat_down",
    "open_drawer",
    "pick_and_lift",
];

fn env(task: &str, copy: bool) -> Env {
    let mut cfg = EnvConfig::new(task);
    cfg.max_steps = 20;
    cfg.goal_in_observation = copy;
    Env::new(&cfg).unwrap()
}

#[test]
fn the_copy_is_the_desired_goal_appended_and_nothing_else_changes() {
    for task in TASKS {
        let (mut plain, mut copied) = (env(task, false), env(task, true));
        let goal_dim = plain.goal_dim();
        assert_eq!(copied.obs_dim(), plain.obs_dim() + goal_dim, "{task}");
        assert_eq!(
            copied.info().observation_layout.last(),
            Some(&("goal_copy", goal_dim)),
            "{task}"
        );
        let check = |a: &panda_rl::env::GoalObs, b: &panda_rl::env::GoalObs, when: &str| {
            let mut want = a.observation.clone();
            want.extend_from_slice(&a.desired_goal);
            assert_eq!(b.observation, want, "{task} {when}");
            assert_eq!(b.achieved_goal, a.achieved_goal, "{task} {when}");
            assert_eq!(b.desired_goal, a.desired_goal, "{task} {when}");
        };
        let (a, b) = (plain.reset(5).unwrap(), copied.reset(5).unwrap());
        check(&a, &b, "after reset");
        for t in 0..6 {
            let action: Vec<f32> = (0..plain.action_dim())
                .map(|i| ((t * 7 + i * 3) % 11) as f32 / 5.0 - 1.0)
                .collect();
            let (sa, sb) = (plain.step(&action).unwrap(), copied.step(&action).unwrap());
            check(&sa.obs, &sb.obs, &format!("after step {t}"));
            assert_eq!(sa.reward, sb.reward, "{task}");
            assert_eq!(plain.state_digest(), copied.state_digest(), "{task}");
        }
    }
}

/// A relabelled goal moves the copy with it (Reach Target moves its target).
#[test]
fn set_goal_moves_the_copy() {
    let mut e = env("reach_target", true);
    let first = e.reset(2).unwrap();
    let goal = [0.4f32, -0.1, 0.3];
    assert_ne!(first.desired_goal, goal);
    let obs = e.set_goal(&goal).unwrap();
    assert_eq!(obs.desired_goal, goal);
    assert_eq!(obs.observation[obs.observation.len() - 3..], goal);
}

fn sweep(variants: &str) -> anyhow::Result<Sweep> {
    let text = format!(
        "name: g\nout: /tmp/unused-goal-copy-sweep\ntasks: [reach_target, push_button]\nseeds: 1\n\
         episodes: 2\nvariants:\n{variants}"
    );
    Sweep::parse(&text, "g.yaml", Path::new("g.yaml"), None)
}

#[test]
fn a_variant_sets_it_for_its_runs_and_run_yaml_records_it_only_when_on() {
    let s = sweep(
        "  plain: {algorithm: random}\n  copy: {algorithm: random, goal_in_observation: true}\n",
    )
    .unwrap();
    assert_eq!(s.runs.len(), 4);
    for r in &s.runs {
        let on = r.spec.variant == "copy";
        assert_eq!(r.spec.goal_in_observation, on);
        assert_eq!(r.spec.env_config().goal_in_observation, on);
        let yaml = r.spec.to_yaml();
        assert_eq!(yaml.contains("goal_in_observation: true"), on, "{yaml}");
        assert_eq!(yaml.contains("goal_in_observation"), on, "{yaml}");
        let back = RunSpec::from_yaml(&yaml, "run.yaml").unwrap();
        assert_eq!(back, r.spec);
    }
    // A grid's combinations keep it.
    let g = sweep(
        "  copy: {algorithm: rbf_dqn, goal_in_observation: true, grid: {beta: [0.5, 2.0]}}\n",
    )
    .unwrap();
    assert_eq!(g.runs.len(), 4);
    assert!(g.runs.iter().all(|r| r.spec.goal_in_observation));
    let e = format!(
        "{:#}",
        sweep("  copy: {algorithm: random, goal_in_observation: 3}\n")
            .err()
            .unwrap()
    );
    assert!(
        e.contains("g.yaml") && e.contains("variants.copy") && e.contains("bool"),
        "{e}"
    );
}

/// A learner trains on the longer input (the agent takes its input size from the env).
#[test]
fn a_run_with_the_copy_trains_to_the_end() {
    let d = scratch("goal_copy_train");
    write(
        &d.join("run.yaml"),
        "task: reach_target\nalgorithm: rbf_dqn\nseed: 3\nepisodes: 3\nmax_steps: 15\n\
         goal_in_observation: true\neval: {every: 3, episodes: 1}\n\
         hyperparameters: {num_centroids: 8, value_hidden: [16], location_hidden: [16], \
         updates_per_episode: 2, batch_size: 8, learning_starts: 16, \
         buffer: {capacity: 1000, her: {strategy: future, k: 2}}}\n",
    );
    train(&d);
    let s = run_status(&d).unwrap();
    assert_eq!(s.episode, 3);
}
