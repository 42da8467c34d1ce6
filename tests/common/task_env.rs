//! Env helpers shared by the task tests: an env per task, episodes checked step by step against
//! the reward contract, observation bits and scripted-probe building blocks.

use panda_rl::env::{Env, EnvConfig, GoalObs, Step};

/// A fresh env of `task` with its default settings.
pub fn env(task: &str) -> Env {
    Env::new(&EnvConfig::new(task)).expect("task builds")
}

/// Checks the reward contract on one step.
pub fn check_step(env: &Env, s: &Step) {
    let r = env.compute_reward(&s.obs.achieved_goal, &s.obs.desired_goal);
    assert_eq!(s.reward, r, "reward differs from compute_reward");
    assert_eq!(s.success, r == 1.0);
    assert_eq!(
        s.success,
        env.detect_success(),
        "{}: goal test {} but success detector {} (ag {:?}, dg {:?})",
        env.info().name,
        s.success,
        env.detect_success(),
        s.obs.achieved_goal,
        s.obs.desired_goal
    );
    assert_eq!(s.terminated, s.success);
    assert!(!(s.terminated && s.truncated));
}

/// Runs one episode; returns (success, steps).
pub fn episode(
    env: &mut Env,
    seed: u64,
    mut policy: impl FnMut(&Env) -> Vec<f32>,
) -> (bool, usize) {
    env.reset(seed).unwrap();
    loop {
        let a = policy(env);
        let s = env.step(&a).unwrap();
        check_step(env, &s);
        if s.terminated || s.truncated {
            return (s.success, env.steps());
        }
    }
}

/// The bits of an observation, achieved and desired goal.
pub fn bits(o: &GoalObs) -> Vec<u32> {
    o.observation
        .iter()
        .chain(&o.achieved_goal)
        .chain(&o.desired_goal)
        .map(|x| x.to_bits())
        .collect()
}

/// The qpos address of a named joint.
pub fn qpos_of(env: &Env, joint: &str) -> usize {
    let m = env.model();
    m.jnt_qposadr(m.id(panda_rl::mujoco::ObjType::Joint, joint).unwrap())
}

/// Whether both finger pads touch the named geom.
pub fn pads_touch(env: &Env, geom: &str) -> bool {
    let m = env.model();
    let g = m.id(panda_rl::mujoco::ObjType::Geom, geom).unwrap();
    let p = panda_rl::env::panda::Panda::new(m).unwrap();
    p.pads_touch(env.data(), g)
}

/// Zero joint velocities with gripper command `a7`.
pub fn hold(a7: f32) -> Vec<f32> {
    let mut a = vec![0.0; 8];
    a[7] = a7;
    a
}
