//! The Panda tasks through the env API, for every task in the registry: every study task solvable
//! by its oracle, a random policy rarely successful, the success detector equal to the reward,
//! bitwise-reproducible episodes, task descriptions consistent with what the env produces.
//! Task-specific probes are in env_task_details.rs.

use crate::common;

use common::task_env::*;
use panda_rl::env::oracle::Oracle;
use panda_rl::env::{tasks, Env, EnvConfig, EnvError};
use panda_rl::rng;
use rand::Rng as _;

/// The paper's five tasks, in its order: the registry's first entries.
const PAPER: &[&str] = &[
    "reach_target",
    "push_button",
    "toilet_seat_down",
    "open_drawer",
    "pick_and_lift",
];
const SEEDS: u64 = 50;

/// The registered tasks that are not debug tasks.
fn study_tasks() -> Vec<&'static str> {
    tasks::NAMES
        .iter()
        .copied()
        .filter(|t| !tasks::info(t).unwrap().debug)
        .collect()
}

/// Runs `check` on every task in `names`, one thread per task; panics name the task.
fn each_in_parallel(names: &[&'static str], check: fn(&'static str)) {
    std::thread::scope(|s| {
        let handles: Vec<_> = names
            .iter()
            .map(|&t| (t, s.spawn(move || check(t))))
            .collect();
        let failed: Vec<_> = handles
            .into_iter()
            .filter_map(|(t, h)| h.join().is_err().then_some(t))
            .collect();
        assert!(failed.is_empty(), "failed on {failed:?}");
    });
}

#[test]
fn the_registry_lists_the_paper_tasks_first_each_with_an_oracle_and_debug_tasks_last() {
    assert_eq!(&tasks::NAMES[..PAPER.len()], PAPER);
    assert_eq!(tasks::NAMES.len(), tasks::REGISTRY.len());
    let study = study_tasks();
    assert_eq!(
        &tasks::NAMES[..study.len()],
        &study[..],
        "debug tasks come last"
    );
    assert_eq!(
        Oracle::tasks(),
        study,
        "every study task has an oracle, no debug task has"
    );
    for (i, t) in tasks::REGISTRY.iter().enumerate() {
        assert_eq!(tasks::NAMES[i], t.name);
        assert!(!tasks::NAMES[..i].contains(&t.name), "{} twice", t.name);
        assert_eq!(tasks::info(t.name).unwrap().name, t.name);
    }
    for t in &tasks::NAMES[study.len()..] {
        let e = Oracle::for_task(t).err().unwrap().to_string();
        assert_eq!(
            e,
            format!("no oracle for task '{t}' (oracles: {})", study.join(", "))
        );
    }
    assert!(Oracle::for_task("nope").is_err());
}

fn oracle_rate(task: &str) -> (u64, f64) {
    let mut env = env(task);
    let mut oracle = Oracle::for_task(task).unwrap();
    let (mut wins, mut steps) = (0, 0);
    for seed in 0..SEEDS {
        let (ok, n) = episode(&mut env, seed, |e| oracle.act(e));
        if ok {
            wins += 1;
            steps += n;
        } else {
            println!("{task}: oracle failed on seed {seed}");
        }
    }
    (wins, steps as f64 / wins.max(1) as f64)
}

fn assert_oracle_solves(task: &'static str) {
    let (wins, mean_steps) = oracle_rate(task);
    println!("{task}: oracle solved {wins}/{SEEDS} resets, {mean_steps:.1} steps on average");
    assert!(
        wins * 100 >= 95 * SEEDS,
        "{task}: oracle solved only {wins}/{SEEDS}"
    );
}

#[test]
fn every_oracle_solves_its_task() {
    each_in_parallel(&Oracle::tasks(), assert_oracle_solves);
}

/// Seeds of the random-policy ceilings: enough that an over-easy task shows (Pick and Lift's
/// earlier sphere placement, lifted by a random policy in 7 of 50 episodes, 14%, would exceed
/// its ceiling of 8 in 100 with probability about 0.94).
const RANDOM_SEEDS: u64 = 100;

/// Random-policy success ceilings of [`RANDOM_SEEDS`] episodes: the measured counts, 0, 0, 8, 0
/// and 7 in the paper's task order, plus one or two. A task not listed gets one in ten.
const CEILING: &[(&str, u64)] = &[
    ("reach_target", 2),
    ("push_button", 2),
    ("toilet_seat_down", 10),
    ("open_drawer", 2),
    ("pick_and_lift", 8),
];

/// Uniform random actions succeed at most the task's ceiling times in [`RANDOM_SEEDS`] 200-step
/// episodes; the count is printed. Every step is checked against the reward contract, so this
/// also covers the detector on random trajectories.
fn assert_random_policy_rarely_succeeds(task: &'static str) {
    let ceiling = CEILING
        .iter()
        .find(|(t, _)| *t == task)
        .map_or(RANDOM_SEEDS / 10, |(_, c)| *c);
    let mut env = env(task);
    let mut wins = 0;
    for seed in 0..RANDOM_SEEDS {
        let mut r = rng::stream(seed, "random_policy", 0);
        let (ok, _) = episode(&mut env, seed, |e| {
            (0..e.action_dim())
                .map(|_| r.gen_range(-1.0f32..=1.0))
                .collect()
        });
        wins += u64::from(ok);
    }
    println!("{task}: random policy succeeded on {wins}/{RANDOM_SEEDS} resets");
    assert!(
        wins <= ceiling,
        "{task}: random policy too successful ({wins}/{RANDOM_SEEDS}, ceiling {ceiling})"
    );
}

#[test]
fn a_random_policy_rarely_solves_a_study_task() {
    each_in_parallel(&study_tasks(), assert_random_policy_rarely_succeeds);
}

/// The observations and state digests of an episode of seeded random actions.
fn trace(env: &mut Env, seed: u64, steps: usize) -> Vec<(Vec<u32>, u64)> {
    let mut r = rng::stream(seed, "trace", 0);
    let mut out = vec![(bits(&env.reset(seed).unwrap()), env.state_digest())];
    for _ in 0..steps {
        let a: Vec<f32> = (0..env.action_dim())
            .map(|_| r.gen_range(-1.0f32..=1.0))
            .collect();
        let s = env.step(&a).unwrap();
        out.push((bits(&s.obs), env.state_digest()));
    }
    out
}

#[test]
fn same_seed_same_episode_bitwise() {
    for task in study_tasks() {
        let (mut a, mut b) = (env(task), env(task));
        let first = trace(&mut a, 11, 60);
        assert_eq!(first, trace(&mut b, 11, 60), "{task}: two envs differ");
        // The same env again, after another episode in between.
        trace(&mut a, 12, 10);
        assert_eq!(first, trace(&mut a, 11, 60), "{task}: a reused env differs");
        let other = trace(&mut b, 12, 0);
        assert_ne!(first[0], other[0], "{task}: seeds 11 and 12 start alike");
    }
}

#[test]
fn task_descriptions_match_what_the_env_produces() {
    for name in tasks::NAMES {
        let mut env = env(name);
        let info = env.info().clone();
        assert_eq!(info.name, *name);
        let o = env.reset(1).unwrap();
        assert_eq!(o.observation.len(), info.obs_dim, "{name}");
        assert_eq!(o.achieved_goal.len(), info.goal_dim, "{name}");
        assert_eq!(o.desired_goal.len(), info.goal_dim, "{name}");
        let layout: usize = info.observation_layout.iter().map(|(_, n)| n).sum();
        assert_eq!(layout, info.obs_dim, "{name}");
        assert!(info.eps > 0.0 && !info.success_rule.is_empty());
        if !info.debug {
            assert_eq!(info.action_dim, 8, "{name}");
            assert_eq!(info.substeps as f64 * info.timestep, 0.05, "{name}");
            assert_eq!(info.observation_layout[0], ("joint_pos", 7), "{name}");
            let (paper, what) = info.paper_state.expect("the paper's state size");
            assert!(paper >= 17 && !what.is_empty(), "{name}");
            assert!(!info.rlbench_success.0.is_empty(), "{name}");
        }
        // A fresh episode is not already solved.
        assert!(!env.detect_success(), "{name}: success at reset");
    }
}

#[test]
fn bad_actions_are_errors_and_out_of_range_actions_are_clipped() {
    let mut a = env("push_button");
    assert!(matches!(a.step(&[0.0; 8]), Err(EnvError::NotReset)));
    a.reset(3).unwrap();
    let e = a.step(&[0.0; 7]).unwrap_err().to_string();
    assert_eq!(e, "action has 7 values, task push_button expects 8");
    let mut bad = [0.0f32; 8];
    bad[4] = f32::NAN;
    let e = a.step(&bad).unwrap_err().to_string();
    assert_eq!(e, "action[4] is NaN: actions must be finite");
    let mut b = env("push_button");
    b.reset(3).unwrap();
    let big = [5.0, -7.0, 1.0, -1.0, 2.0, 0.5, -0.5, 9.0];
    let clipped = [1.0, -1.0, 1.0, -1.0, 1.0, 0.5, -0.5, 1.0];
    let (sa, sb) = (a.step(&big).unwrap(), b.step(&clipped).unwrap());
    assert_eq!(bits(&sa.obs), bits(&sb.obs));
    let e = Env::new(&EnvConfig::new("push_butt"))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("unknown task 'push_butt'") && e.contains("reach_target"),
        "{e}"
    );
}

#[test]
fn reach_target_eps_is_configurable() {
    let mut cfg = EnvConfig::new("reach_target");
    cfg.eps = Some(0.05);
    let mut env = Env::new(&cfg).unwrap();
    assert_eq!(env.info().eps, 0.05);
    let mut oracle = Oracle::for_task("reach_target").unwrap();
    let (ok, _) = episode(&mut env, 4, |e| oracle.act(e));
    assert!(ok);
    let o = env.observe();
    let d = env.goal_space().distance(&o.achieved_goal, &o.desired_goal);
    assert!(
        d <= 0.05 && d > 0.01,
        "the looser threshold ends the episode earlier ({d})"
    );
}
