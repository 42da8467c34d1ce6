//! `push_button`: press a spring-loaded button.
//!
//! Reset: the arm at home with the gripper open; the button housing (a mocap body) uniform in
//! x in [0.35, 0.6], y in [-0.25, 0.25] m on the table, yaw uniform in [-pi, pi] (RLBench).
//!
//! Observation (23): the robot part (22) and button_depth 1 (slide travel, m). The button's
//! position reaches the learner once, as the desired goal's press point (7 mm above the cap
//! top at rest; the cap is round, so its yaw does not matter): the paper's pruned 17 (joint
//! positions, tip pose, button position) are observation + goal.
//!
//! Success (RLBench): the button joint moved more than [`PRESS_DEPTH`] = 3 mm.
//!
//! Goal space (4 dims), chosen so that the goal test is exactly the pressed test while HER goals
//! still come from the tip position:
//! - phi(s) = [p, f] where f is [`PRESSED_FLAG`] (0.1) when the travel exceeds 3 mm, else 0,
//!   and p is the TCP xyz while not pressed and the press point (below) while pressed;
//! - g = [press point, 0.1], the press point being where the TCP is when a gripper pointing down
//!   has pushed the cap 5 mm: cap top at rest - 5 mm + 12 mm (pad bottom to TCP);
//! - eps = 0.01 m. Because the flag differs by 0.1 > eps whenever the button is not pressed and
//!   p = g whenever it is, ||phi(s) - g|| <= eps holds exactly when the button is pressed, for
//!   any eps < 0.1. A plain TCP ball cannot match a pressed button (the press can be made with
//!   any part of the pads, and hovering above the cap is within 1 cm of any press point).
//!   Relabelled HER goals are [future TCP, 0] ("reach there") or the real goal. The flag is
//!   small so that relabelled goals lie close to the real one in the learner's input: what is
//!   learnt about reaching a point carries over to reaching the press point.

use super::Registered;
use crate::env::control::{Script, TcpController, MAX_SPEED};
use crate::env::panda::{self, Panda};
use crate::env::scene::{self, PandaTaskInfo, TableArea};
use crate::env::{Env, EnvConfig, EnvError, GoalObs, GoalSpace, Task, TaskInfo};
use crate::mujoco::{Data, Model, ObjType};
use crate::rng::Rng;
use std::f64::consts::PI;

pub const NAME: &str = "push_button";
pub const SCENE: &str = "push_button.xml";
/// The button's base (a mocap body).
const BASE: &str = "button_base";
pub const EPS: f64 = 0.01;
/// The goal's pressed dimension when the button is pressed (eps must stay below it).
pub const PRESSED_FLAG: f32 = 0.1;
/// RLBench's success condition: travel beyond this (m).
pub const PRESS_DEPTH: f64 = 0.003;
/// Height of the cap top at rest above the housing's base (m).
pub const CAP_TOP: f64 = 0.05;
/// Pad bottom to TCP along the hand axis (m).
pub const PAD_REACH: f64 = 0.012;
/// The TCP's height above the base at the press point.
pub const PRESS_POINT_HEIGHT: f64 = CAP_TOP - 0.005 + PAD_REACH;
/// Where a reset puts the housing.
pub const AREA: TableArea = TableArea {
    low: [0.35, -0.25],
    high: [0.6, 0.25],
    yaw: PI,
};

const INFO: PandaTaskInfo = PandaTaskInfo {
    name: NAME,
    scene: SCENE,
    summary: "press a spring-loaded button whose housing is placed on the table with random \
              position and yaw",
    extra_obs: &[("button_depth", 1)],
    goal_dim: 4,
    success_rule: "phi(s) = [p, f] with f = 0.1 iff button travel > 3 mm (RLBench), else 0; p = \
                   TCP xyz when not pressed and the press point when pressed; g = [press point, \
                   0.1] (press point = cap top at rest + 7 mm); success when ||phi(s) - g|| <= \
                   eps, which is exactly 'pressed' for any eps < 0.1",
    randomisation: "arm at home, gripper open; housing uniform in x 0.35..0.6, y -0.25..0.25 m \
                    on the table, yaw uniform in -pi..pi",
    paper_state: (17, "joint positions 7, tip pose 7 and button position 3; ours adds joint velocities, the finger opening and the button travel, and holds the button position (as the press point) only in the goal, with the pressed flag"),
    rlbench_success: ("the button's joint moved more than 3 mm", None),
};

pub struct PushButton {
    model: Model,
    panda: Panda,
    base_mocap: usize,
    button_qpos: usize,
    eps: f64,
    /// The desired goal's flag: [`PRESSED_FLAG`] from every reset; [`Task::set_goal`] changes it.
    goal_flag: f32,
}

impl PushButton {
    pub fn new(cfg: &EnvConfig) -> Result<Self, EnvError> {
        let model = scene::load_scene(SCENE)?;
        let panda = Panda::new(&model)?.with_gripper(cfg.gripper);
        let base_mocap = scene::mocap_of(&model, BASE)?;
        let button = model.id(ObjType::Joint, "button")?;
        let eps = cfg.eps.unwrap_or(EPS);
        if eps as f32 >= PRESSED_FLAG {
            return Err(EnvError::Invalid(format!(
                "push_button: eps must be below {PRESSED_FLAG} (the pressed flag is a goal dimension), got {eps}"
            )));
        }
        Ok(PushButton {
            panda,
            base_mocap,
            button_qpos: model.jnt_qposadr(button),
            model,
            eps,
            goal_flag: PRESSED_FLAG,
        })
    }

    fn depth(&self, data: &Data) -> f64 {
        data.qpos()[self.button_qpos]
    }

    fn pressed(&self, data: &Data) -> bool {
        self.depth(data) > PRESS_DEPTH
    }

    /// Centre of the cap top at rest (world).
    pub fn cap_top(data: &Data, base_mocap: usize) -> [f64; 3] {
        let b = scene::mocap_pos(data, base_mocap);
        [b[0], b[1], b[2] + CAP_TOP]
    }

    fn press_point(&self, data: &Data) -> [f64; 3] {
        let b = scene::mocap_pos(data, self.base_mocap);
        [b[0], b[1], b[2] + PRESS_POINT_HEIGHT]
    }
}

impl Task for PushButton {
    fn info(&self) -> TaskInfo {
        INFO.task_info(&self.model, self.eps)
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn goal_space(&self) -> GoalSpace {
        GoalSpace::new(4, self.eps)
    }

    fn reset(&mut self, data: &mut Data, rng: &mut Rng) -> Result<(), EnvError> {
        self.panda.set_home(data);
        AREA.draw(rng).set_mocap(data, self.base_mocap);
        self.goal_flag = PRESSED_FLAG;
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
        observation.push(self.depth(data) as f32);
        let pressed = self.pressed(data);
        let press_point = scene::f32s(&self.press_point(data));
        let p = if pressed {
            press_point
        } else {
            scene::f32s(&self.panda.tcp_pos(data))
        };
        GoalObs {
            observation,
            achieved_goal: vec![p[0], p[1], p[2], if pressed { PRESSED_FLAG } else { 0.0 }],
            desired_goal: vec![
                press_point[0],
                press_point[1],
                press_point[2],
                self.goal_flag,
            ],
        }
    }

    /// Moves the housing so that its press point is `goal[..3]` (same yaw).
    fn set_goal(&mut self, data: &mut Data, goal: &[f32]) -> Result<(), EnvError> {
        let [x, y, z] = [goal[0], goal[1], goal[2]].map(f64::from);
        scene::set_mocap_pos(data, self.base_mocap, [x, y, z - PRESS_POINT_HEIGHT]);
        self.goal_flag = goal[3];
        Ok(())
    }

    fn detect_success(&self, data: &Data) -> bool {
        self.pressed(data)
    }
}

/// The task's registry entry.
pub const REGISTERED: Registered = Registered {
    name: NAME,
    build: |cfg| Ok(Box::new(PushButton::new(cfg)?)),
    oracle: Some(|model| Ok(Box::new(Oracle::bind(model)?))),
};

/// Oracle: close the gripper, go 5 cm above the cap, descend at 8 cm/s aiming 8 mm into it.
struct Oracle {
    base: usize,
    pressing: bool,
}

impl Oracle {
    fn bind(model: &Model) -> Result<Self, EnvError> {
        Ok(Oracle {
            base: scene::mocap_of(model, BASE)?,
            pressing: false,
        })
    }
}

impl Script for Oracle {
    fn begin(&mut self, _ctl: &TcpController, _data: &Data) {
        self.pressing = false;
    }

    fn act(&mut self, ctl: &mut TcpController, env: &Env) -> Result<Vec<f32>, EnvError> {
        let data = env.data();
        let top = PushButton::cap_top(data, self.base);
        let reach = PAD_REACH;
        let above = [top[0], top[1], top[2] + reach + 0.05];
        let down = panda::down_orientation(0.0);
        if !self.pressing && ctl.tcp_distance(data, &above) < 0.004 {
            self.pressing = true;
        }
        if !self.pressing {
            ctl.move_tcp(data, above, down, MAX_SPEED, -1.0)
        } else {
            // Aim below the press point; the button's travel stops the fingers.
            let press = [top[0], top[1], top[2] + reach - 0.008];
            ctl.move_tcp(data, press, down, 0.08, -1.0)
        }
    }
}
