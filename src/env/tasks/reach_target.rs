//! `reach_target`: move the tool centre point to a target sphere.
//!
//! Reset: the arm at [`HOME`](crate::env::panda::HOME) with the gripper open; the target uniform in
//! the box x in [0.25, 0.6], y in [-0.3, 0.3], z in [0.05, 0.45] m (base frame, table top at
//! z = 0), redrawn until it is at least 0.1 m from the start TCP.
//!
//! Observation (22): the robot part (joint_pos 7, joint_vel 7, finger_opening 1, tcp_pos 3,
//! tcp_quat 4). The target is the desired goal and reaches the learner only there (the paper's
//! pruned state, joint positions, tip pose and target, is observation + goal); joint velocities
//! and the finger opening are added because the servos make them part of the Markov state.
//!
//! Goal: phi(s) = TCP xyz, g = target centre; success when ||phi(s) - g|| <= eps, eps = 0.01 m
//! (the paper's; RLBench's detection sphere has r = 0.025 m). `EnvConfig.eps` changes it, and
//! the success detector follows.

use super::Registered;
use crate::env::control::{Script, TcpController, MAX_SPEED};
use crate::env::panda::{self, Panda};
use crate::env::scene::{self, PandaTaskInfo};
use crate::env::{Env, EnvConfig, EnvError, GoalObs, GoalSpace, Task, TaskInfo};
use crate::mujoco::{Data, Model};
use crate::rng::Rng;

pub const NAME: &str = "reach_target";
pub const SCENE: &str = "reach_target.xml";
/// The target sphere (a mocap body).
const TARGET: &str = "target";
pub const EPS: f64 = 0.01;
pub const TARGET_LOW: [f64; 3] = [0.25, -0.3, 0.05];
pub const TARGET_HIGH: [f64; 3] = [0.6, 0.3, 0.45];
pub const MIN_START_DISTANCE: f64 = 0.1;

const INFO: PandaTaskInfo = PandaTaskInfo {
    name: NAME,
    scene: SCENE,
    summary: "move the tool centre point to a target sphere placed uniformly in a box \
              in front of the robot",
    extra_obs: &[],
    goal_dim: 3,
    success_rule: "phi(s) = TCP xyz, g = target centre; success when \
                   ||phi(s) - g|| <= eps",
    randomisation: "arm at home, gripper open; target uniform in x 0.25..0.6, \
                    y -0.3..0.3, z 0.05..0.45 m, at least 0.1 m from the start TCP",
    paper_state: (17, "joint positions 7, tip pose 7 and target 3; ours adds joint velocities 7 and the finger opening 1 (servo state) and holds the target only in the goal"),
    rlbench_success: ("the tip inside the target's proximity sensor (a sphere of about 0.025 m radius)", Some("ours: within eps = 0.01 m, the paper's threshold")),
};

pub struct ReachTarget {
    model: Model,
    panda: Panda,
    target_mocap: usize,
    eps: f64,
}

impl ReachTarget {
    pub fn new(cfg: &EnvConfig) -> Result<Self, EnvError> {
        let model = scene::load_scene(SCENE)?;
        let panda = Panda::new(&model)?.with_gripper(cfg.gripper);
        let target_mocap = scene::mocap_of(&model, TARGET)?;
        Ok(ReachTarget {
            panda,
            target_mocap,
            model,
            eps: cfg.eps.unwrap_or(EPS),
        })
    }

    fn target(&self, data: &Data) -> [f64; 3] {
        scene::mocap_pos(data, self.target_mocap)
    }
}

impl Task for ReachTarget {
    fn info(&self) -> TaskInfo {
        INFO.task_info(&self.model, self.eps)
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn goal_space(&self) -> GoalSpace {
        GoalSpace::new(3, self.eps)
    }

    fn reset(&mut self, data: &mut Data, rng: &mut Rng) -> Result<(), EnvError> {
        self.panda.set_home(data);
        data.forward()?;
        let start = self.panda.tcp_pos(data);
        let target = loop {
            let t = scene::uniform_in_box(rng, &TARGET_LOW, &TARGET_HIGH);
            if scene::distance(&t, &start) >= MIN_START_DISTANCE {
                break t;
            }
        };
        scene::set_mocap_pos(data, self.target_mocap, target);
        self.panda.compensate_gravity(data)?;
        data.forward()?;
        Ok(())
    }

    fn apply_action(&mut self, data: &mut Data, action: &[f64]) -> Result<(), EnvError> {
        self.panda.apply_action(data, action, None)
    }

    fn observe(&self, data: &Data) -> GoalObs {
        let mut observation = Vec::with_capacity(INFO.obs_dim());
        self.panda.observe_into(data, &mut observation);
        let target = scene::f32s(&self.target(data));
        GoalObs {
            observation,
            achieved_goal: scene::f32s(&self.panda.tcp_pos(data)).to_vec(),
            desired_goal: target.to_vec(),
        }
    }

    fn set_goal(&mut self, data: &mut Data, goal: &[f32]) -> Result<(), EnvError> {
        let target = [goal[0], goal[1], goal[2]].map(f64::from);
        scene::set_mocap_pos(data, self.target_mocap, target);
        Ok(())
    }

    fn detect_success(&self, data: &Data) -> bool {
        scene::distance(&self.panda.tcp_pos(data), &self.target(data)) <= self.eps
    }
}

/// The task's registry entry.
pub const REGISTERED: Registered = Registered {
    name: NAME,
    build: |cfg| Ok(Box::new(ReachTarget::new(cfg)?)),
    oracle: Some(|model| Ok(Box::new(Oracle::bind(model)?))),
};

/// Oracle: straight to the target, gripper pointing down.
struct Oracle {
    target: usize,
}

impl Oracle {
    fn bind(model: &Model) -> Result<Self, EnvError> {
        Ok(Oracle {
            target: scene::mocap_of(model, TARGET)?,
        })
    }
}

impl Script for Oracle {
    fn act(&mut self, ctl: &mut TcpController, env: &Env) -> Result<Vec<f32>, EnvError> {
        let data = env.data();
        let target = scene::mocap_pos(data, self.target);
        ctl.move_tcp(data, target, panda::down_orientation(0.0), MAX_SPEED, 1.0)
    }
}
