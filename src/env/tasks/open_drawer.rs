//! `open_drawer`: pull the bottom drawer of a cabinet open.
//!
//! Reset: the cabinet (a mocap body, drawers closed) uniform in x in [0.7, 0.75], y in
//! [-0.1, 0.1] m with its base yaw uniform in [-pi/4, pi/4] (RLBench), drawers facing the robot.
//! As in the paper, the episode starts with the gripper grasping the bottom drawer's handle (a
//! smooth 12 mm bar sticking 5.4 cm out of the panel along the pull direction, no knob): a
//! deterministic pre-grasp, not counted as agent steps, solves IK for the
//! TCP on the stem 4.5 cm out of the panel with the gripper pointing down, closing across the
//! stem and rolled 34 degrees about it (so that the wrist clears the handles above), puts the
//! fingers just open around it, closes the gripper and lets the scene settle for
//! 0.3 s. Pulling, only the squeezing fingers' friction moves the drawer: open fingers slide off
//! the bar's end, as they slide off RLBench's bar handle. (A horizontal hand at the bottom drawer's height,
//! 9 cm above the table, is out of the Panda's range: the wrist would hit the table or joint 5/6
//! limits.) A placement whose IK does not converge or whose handle is not held is an
//! [`EnvError::Placement`]: `Env::reset` retries it with a derived seed. The agent then has
//! all 8 action dims, `a[7]` included: it can let go.
//!
//! Observation (38): the robot part (22), cabinet_pos 3, cabinet_quat 4 (w, x, y, z),
//! drawer_pos 3 and drawer_vel 3 (bottom, middle, top; m out), bottom_handle_pos 3.
//!
//! Goal: phi(s) = [bottom drawer slide position], g = [0.2] (fully open), eps = 0.05 m. The
//! slide's range ends at 0.2 m, so ||phi(s) - g|| <= 0.05 is exactly RLBench's "the drawer moved
//! more than 0.15 m". A different eps moves the goal window; the success detector stays
//! RLBench's condition.

use super::Registered;
use crate::env::control::{Script, TcpController};
use crate::env::panda::{self, Panda};
use crate::env::scene::{self, PandaTaskInfo, PreGrasp, TableArea};
use crate::env::{Env, EnvConfig, EnvError, GoalObs, GoalSpace, Task, TaskInfo};
use crate::mujoco::{Data, Model, ObjType};
use crate::rng::Rng;
use std::f64::consts::FRAC_PI_4;

pub const NAME: &str = "open_drawer";
pub const SCENE: &str = "open_drawer.xml";
/// The cabinet (a mocap body).
const CABINET: &str = "cabinet";
pub const EPS: f64 = 0.05;
/// The desired slide position: fully open (the end of its range).
pub const OPEN: f64 = 0.2;
/// RLBench's success condition: the drawer moved more than this (m).
pub const OPEN_TRAVEL: f64 = 0.15;
/// Where a reset puts the cabinet.
pub const AREA: TableArea = TableArea {
    low: [0.7, -0.1],
    high: [0.75, 0.1],
    yaw: FRAC_PI_4,
};
/// Half the handle stem's thickness across the fingers (m).
pub const HANDLE_HALF: f64 = 0.006;
/// The gripper's roll about the handle's stem in the pre-grasp (rad): the wrist leans sideways,
/// clear of the handles above.
pub const GRASP_ROLL: f64 = -0.6;

/// The pre-grasp orientation for a cabinet at `yaw`: pointing down, closing across the stem,
/// rolled by [`GRASP_ROLL`] about the stem's axis.
pub fn grasp_orientation(yaw: f64) -> [f64; 9] {
    let stem = [yaw.cos(), yaw.sin(), 0.0];
    panda::mat_mul(
        &panda::axis_rotation(stem, GRASP_ROLL),
        &panda::down_orientation(yaw),
    )
}
pub const DRAWERS: [&str; 3] = ["drawer_bottom", "drawer_middle", "drawer_top"];

const INFO: PandaTaskInfo = PandaTaskInfo {
    name: NAME,
    scene: SCENE,
    summary: "pull the bottom drawer of a three-drawer cabinet open, starting with its \
              handle grasped",
    extra_obs: &[
        ("cabinet_pos", 3),
        ("cabinet_quat_wxyz", 4),
        ("drawer_pos", 3),
        ("drawer_vel", 3),
        ("bottom_handle_pos", 3),
    ],
    goal_dim: 1,
    success_rule: "phi(s) = bottom drawer slide position (0 closed .. 0.2 m, its range), \
                   g = 0.2; success when |phi(s) - g| <= eps; at eps = 0.05 this is \
                   exactly RLBench's 'drawer moved more than 0.15 m'",
    randomisation: "cabinet uniform in x 0.7..0.75, y -0.1..0.1 m, base yaw -pi/4..pi/4 \
                    (RLBench); pre-grasp: IK to the bottom handle's stem, gripper \
                    down, rolled 34 deg about the stem, closed on it, 0.3 s settling; then all 8 \
                    action dims are the agent's",
    paper_state: (45, "RLBench's low-dimensional state (the paper does not list it); ours keeps the robot, the cabinet's pose, the three slides, their velocities and the bottom handle's position, and drops joint forces and touch forces"),
    rlbench_success: ("the bottom drawer moved more than 0.15 m", None),
};

pub struct OpenDrawer {
    model: Model,
    panda: Panda,
    cabinet_mocap: usize,
    drawer_qpos: [usize; 3],
    drawer_dof: [usize; 3],
    handle_site: usize,
    handle_geom: usize,
    /// The desired slide position: [`OPEN`] from every reset; [`Task::set_goal`] changes it.
    goal_slide: f32,
}

impl OpenDrawer {
    pub fn new(cfg: &EnvConfig) -> Result<Self, EnvError> {
        let model = scene::load_scene(SCENE)?;
        let panda = Panda::new(&model)?.with_gripper(cfg.gripper);
        let mut drawer_qpos = [0; 3];
        let mut drawer_dof = [0; 3];
        for (i, name) in DRAWERS.iter().enumerate() {
            let j = model.id(ObjType::Joint, name)?;
            drawer_qpos[i] = model.jnt_qposadr(j);
            drawer_dof[i] = model.jnt_dofadr(j);
        }
        Ok(OpenDrawer {
            panda,
            cabinet_mocap: scene::mocap_of(&model, CABINET)?,
            drawer_qpos,
            drawer_dof,
            handle_site: model.id(ObjType::Site, "drawer_bottom_handle")?,
            handle_geom: model.id(ObjType::Geom, "drawer_bottom_handle")?,
            goal_slide: OPEN as f32,
            model,
        })
    }

    fn bottom(&self, data: &Data) -> f64 {
        data.qpos()[self.drawer_qpos[0]]
    }
}

impl Task for OpenDrawer {
    fn info(&self) -> TaskInfo {
        INFO.task_info(&self.model, EPS)
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn goal_space(&self) -> GoalSpace {
        GoalSpace::new(1, EPS)
    }

    fn reset(&mut self, data: &mut Data, rng: &mut Rng) -> Result<(), EnvError> {
        let place = AREA.draw(rng);
        place.set_mocap(data, self.cabinet_mocap);
        self.goal_slide = OPEN as f32;
        for (&a, &d) in self.drawer_qpos.iter().zip(&self.drawer_dof) {
            data.qpos_mut()[a] = 0.0;
            data.qvel_mut()[d] = 0.0;
        }
        self.panda.set_home(data);
        data.forward()?;
        let cabinet = format!("a cabinet at {place}");
        let grasp = PreGrasp {
            task: NAME,
            pos: data.site_pos(self.handle_site),
            rot: grasp_orientation(place.yaw),
            finger: HANDLE_HALF + 0.003,
            held: self.handle_geom,
            target_name: &cabinet,
            held_name: &format!("the handle of {cabinet}"),
        };
        grasp.run(&mut self.panda, data)
    }

    fn apply_action(&mut self, data: &mut Data, action: &[f64]) -> Result<(), EnvError> {
        self.panda.apply_action(data, action, None)
    }

    fn observe(&self, data: &Data) -> GoalObs {
        let mut observation = Vec::with_capacity(INFO.obs_dim());
        self.panda.observe_into(data, &mut observation);
        scene::push_mocap_pose(data, self.cabinet_mocap, &mut observation);
        observation.extend(self.drawer_qpos.iter().map(|&a| data.qpos()[a] as f32));
        observation.extend(self.drawer_dof.iter().map(|&a| data.qvel()[a] as f32));
        observation.extend(scene::f32s(&data.site_pos(self.handle_site)));
        GoalObs {
            observation,
            achieved_goal: vec![self.bottom(data) as f32],
            desired_goal: vec![self.goal_slide],
        }
    }

    fn set_goal(&mut self, _data: &mut Data, goal: &[f32]) -> Result<(), EnvError> {
        self.goal_slide = goal[0];
        Ok(())
    }

    fn detect_success(&self, data: &Data) -> bool {
        self.bottom(data) > OPEN_TRAVEL
    }
}

/// The task's registry entry.
pub const REGISTERED: Registered = Registered {
    name: NAME,
    build: |cfg| Ok(Box::new(OpenDrawer::new(cfg)?)),
    oracle: Some(|model| Ok(Box::new(Oracle::bind(model)?))),
};

/// Oracle: keep the grasp orientation and pull straight out of the cabinet at 12 cm/s; the
/// slide's end stops the drawer.
struct Oracle {
    cabinet: usize,
    /// The TCP pose at the start of the episode.
    start_pos: [f64; 3],
    start_rot: [f64; 9],
}

impl Oracle {
    fn bind(model: &Model) -> Result<Self, EnvError> {
        Ok(Oracle {
            cabinet: scene::mocap_of(model, CABINET)?,
            start_pos: [0.0; 3],
            start_rot: [0.0; 9],
        })
    }
}

impl Script for Oracle {
    fn begin(&mut self, ctl: &TcpController, data: &Data) {
        self.start_pos = ctl.panda().tcp_pos(data);
        self.start_rot = ctl.panda().tcp_mat(data);
    }

    fn act(&mut self, ctl: &mut TcpController, env: &Env) -> Result<Vec<f32>, EnvError> {
        let data = env.data();
        let r = self.start_rot;
        let p = self.start_pos;
        let yaw = scene::mocap_yaw(data, self.cabinet);
        let pull = [-yaw.cos(), -yaw.sin(), 0.0];
        let target = std::array::from_fn(|i| p[i] + 0.22 * pull[i]);
        ctl.move_tcp(data, target, r, 0.12, -1.0)
    }
}
