//! `toilet_seat_down`: push the raised toilet lid past its balance point so that it falls shut.
//!
//! Reset: the arm at home with the gripper open; the toilet (a mocap body) uniform in
//! x in [0.45, 0.6], y in [-0.2, 0.2] m on the table with its front (local +x) turned by a yaw
//! uniform in [-pi/2, pi/2] from world +x, i.e. facing away from the robot or sideways, so that
//! the back of the raised lid can be reached (RLBench draws the yaw from [-pi, pi]; facing the
//! robot, the lid would have to be hooked from the far side). The lid starts up at
//! [`LID_UP`] = 1.8 rad, leaning back against its stop; its balance point is
//! [`BALANCE`] = 1.504 rad; below it gravity closes the lid, slowed by the hinge damping.
//!
//! Observation (31): the robot part (22), toilet_pos 3, toilet_quat 4 (w, x, y, z), lid_angle 1
//! (0 closed), lid_velocity 1.
//!
//! Goal: phi(s) = [lid hinge angle], g = [0] (closed), eps = 0.1 rad. The lid cannot go below 0
//! (its range), so ||phi(s) - g|| <= 0.1 is exactly RLBench's "the hinge moved more than 1.7 rad
//! from its start" (start 1.8). A different eps moves the goal window; the success detector
//! stays RLBench's condition.

use super::Registered;
use crate::env::control::{Script, TcpController, MAX_SPEED};
use crate::env::panda::{self, Panda};
use crate::env::scene::{self, PandaTaskInfo, TableArea};
use crate::env::{Env, EnvConfig, EnvError, GoalObs, GoalSpace, Task, TaskInfo};
use crate::mujoco::{Data, Model, ObjType};
use crate::rng::Rng;
use std::f64::consts::FRAC_PI_2;

pub const NAME: &str = "toilet_seat_down";
pub const SCENE: &str = "toilet_seat_down.xml";
/// The toilet (a mocap body) and its lid's hinge joint.
const TOILET: &str = "toilet";
const LID: &str = "lid";
pub const EPS: f64 = 0.1;
/// The lid's start angle, against its upper stop (rad).
pub const LID_UP: f64 = 1.8;
/// RLBench's success condition: the lid moved more than this from its start (rad).
pub const LID_TRAVEL: f64 = 1.7;
/// Lid angle at which its centre of mass is over the hinge (rad).
pub const BALANCE: f64 = FRAC_PI_2 - 0.0666;
/// Where a reset puts the toilet.
pub const AREA: TableArea = TableArea {
    low: [0.45, -0.2],
    high: [0.6, 0.2],
    yaw: FRAC_PI_2,
};
/// The hinge in the toilet frame (m).
pub const HINGE: [f64; 3] = [-0.09, 0.0, 0.156];
pub const LID_LENGTH: f64 = 0.18;
pub const LID_THICKNESS: f64 = 0.012;

const INFO: PandaTaskInfo = PandaTaskInfo {
    name: NAME,
    scene: SCENE,
    summary: "push the raised toilet lid past its balance point so that it falls shut",
    extra_obs: &[
        ("toilet_pos", 3),
        ("toilet_quat_wxyz", 4),
        ("lid_angle", 1),
        ("lid_velocity", 1),
    ],
    goal_dim: 1,
    success_rule: "phi(s) = lid hinge angle (0 closed, starts at 1.8 rad), g = 0; success when \
                   |phi(s) - g| <= eps; at eps = 0.1 this is exactly RLBench's 'hinge moved \
                   more than 1.7 rad'",
    randomisation: "arm at home, gripper open; toilet uniform in x 0.45..0.6, y -0.2..0.2 m, \
                    front turned by a yaw uniform in -pi/2..pi/2 from world +x (RLBench: \
                    -pi..pi); lid up at 1.8 rad",
    paper_state: (101, "RLBench's full low-dimensional state; ours keeps the robot, the toilet's pose and the lid's angle and velocity, and drops joint forces, touch forces and the scene's other objects"),
    rlbench_success: ("the seat hinge moved more than 1.7 rad from its start", None),
};

pub struct ToiletSeatDown {
    model: Model,
    panda: Panda,
    toilet_mocap: usize,
    lid_qpos: usize,
    lid_dof: usize,
    eps: f64,
    /// The desired lid angle: 0 (closed) from every reset; [`Task::set_goal`] changes it.
    goal_angle: f32,
}

impl ToiletSeatDown {
    pub fn new(cfg: &EnvConfig) -> Result<Self, EnvError> {
        let model = scene::load_scene(SCENE)?;
        let panda = Panda::new(&model)?.with_gripper(cfg.gripper);
        let lid = model.id(ObjType::Joint, LID)?;
        Ok(ToiletSeatDown {
            panda,
            toilet_mocap: scene::mocap_of(&model, TOILET)?,
            lid_qpos: model.jnt_qposadr(lid),
            lid_dof: model.jnt_dofadr(lid),
            model,
            eps: cfg.eps.unwrap_or(EPS),
            goal_angle: 0.0,
        })
    }

    fn lid(&self, data: &Data) -> f64 {
        data.qpos()[self.lid_qpos]
    }
}

impl Task for ToiletSeatDown {
    fn info(&self) -> TaskInfo {
        INFO.task_info(&self.model, self.eps)
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn goal_space(&self) -> GoalSpace {
        GoalSpace::new(1, self.eps)
    }

    fn reset(&mut self, data: &mut Data, rng: &mut Rng) -> Result<(), EnvError> {
        self.panda.set_home(data);
        AREA.draw(rng).set_mocap(data, self.toilet_mocap);
        data.qpos_mut()[self.lid_qpos] = LID_UP;
        data.qvel_mut()[self.lid_dof] = 0.0;
        self.goal_angle = 0.0;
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
        scene::push_mocap_pose(data, self.toilet_mocap, &mut observation);
        let angle = self.lid(data) as f32;
        observation.push(angle);
        observation.push(data.qvel()[self.lid_dof] as f32);
        GoalObs {
            observation,
            achieved_goal: vec![angle],
            desired_goal: vec![self.goal_angle],
        }
    }

    fn set_goal(&mut self, _data: &mut Data, goal: &[f32]) -> Result<(), EnvError> {
        self.goal_angle = goal[0];
        Ok(())
    }

    fn detect_success(&self, data: &Data) -> bool {
        LID_UP - self.lid(data) > LID_TRAVEL
    }
}

/// The task's registry entry.
pub const REGISTERED: Registered = Registered {
    name: NAME,
    build: |cfg| Ok(Box::new(ToiletSeatDown::new(cfg)?)),
    oracle: Some(|model| Ok(Box::new(Oracle::bind(model)?))),
};

/// Oracle: above and behind the raised lid (seen from its hinge), down, push forward at 15 cm/s
/// until the lid is 0.3 rad past its balance point, then back off and let it fall.
struct Oracle {
    toilet: usize,
    /// The lid hinge's qpos address.
    lid: usize,
    phase: usize,
}

impl Oracle {
    fn bind(model: &Model) -> Result<Self, EnvError> {
        let lid = model.id(ObjType::Joint, LID)?;
        Ok(Oracle {
            toilet: scene::mocap_of(model, TOILET)?,
            lid: model.jnt_qposadr(lid),
            phase: 0,
        })
    }
}

impl Script for Oracle {
    fn begin(&mut self, _ctl: &TcpController, _data: &Data) {
        self.phase = 0;
    }

    fn act(&mut self, ctl: &mut TcpController, env: &Env) -> Result<Vec<f32>, EnvError> {
        let data = env.data();
        let m = self.toilet;
        let base = scene::mocap_pos(data, m);
        let yaw = scene::mocap_yaw(data, m);
        let f = [yaw.cos(), yaw.sin()];
        let lid = data.qpos()[self.lid];
        // Where the lid's back face is at the push height, in the toilet's forward coordinate.
        let push_height = 0.09;
        let (s_up, c_up) = LID_UP.sin_cos();
        let along = (push_height - LID_THICKNESS * c_up) / s_up;
        let face = HINGE[0] + along * c_up - LID_THICKNESS * s_up;
        let at = |forward: f64, up: f64| {
            [
                base[0] + forward * f[0],
                base[1] + forward * f[1],
                base[2] + HINGE[2] + up,
            ]
        };
        let behind = at(face - 0.07, push_height);
        let above_behind = at(face - 0.07, push_height + 0.15);
        let rot = panda::down_orientation(yaw);
        if self.phase == 0 && ctl.tcp_distance(data, &above_behind) < 0.01 {
            self.phase = 1;
        }
        if self.phase == 1 && ctl.tcp_distance(data, &behind) < 0.005 {
            self.phase = 2;
        }
        if self.phase == 2 && lid < BALANCE - 0.3 {
            self.phase = 3;
        }
        match self.phase {
            0 => ctl.move_tcp(data, above_behind, rot, MAX_SPEED, -1.0),
            1 => ctl.move_tcp(data, behind, rot, MAX_SPEED, -1.0),
            2 => ctl.move_tcp(data, at(face + 0.15, push_height), rot, 0.15, -1.0),
            _ => ctl.move_tcp(data, above_behind, rot, MAX_SPEED, -1.0),
        }
    }
}
