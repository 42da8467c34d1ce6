//! `pick_and_lift`: lift a grasped block into a success sphere.
//!
//! Reset (as in the paper, the block starts grasped and the gripper is locked closed):
//! - the block (5 cm, 0.1 kg) on the table uniform in x in [0.4, 0.6], y in [-0.2, 0.2] m, yaw
//!   uniform in [-pi, pi] (RLBench);
//! - the success sphere (r 0.04 m) uniform in its own boundary, independently of the block (as
//!   RLBench samples it): x in [0.3, 0.7], y in [-0.3, 0.3], height in [0.15, 0.3] m above the
//!   table;
//! - deterministic pre-grasp, not counted as agent steps: IK puts the TCP 5 mm above the block
//!   centre with the gripper pointing down and its closing axis normal to a pair of block faces
//!   (the grasp yaw nearest to the home yaw), the fingers just open around the block; the gripper
//!   then closes and the scene settles for 0.3 s. A placement whose
//!   IK does not converge or whose block is not held is an [`EnvError::Placement`]: `Env::reset`
//!   retries it with a derived seed.
//!
//! Action: `a[7]` is ignored; the gripper target stays closed (about 50 N of squeeze).
//!
//! Observation (30): the robot part (22), block_pos 3, block_quat 4 (w, x, y, z), held 1 (both
//! pads touch the block). The sphere is the desired goal and reaches the learner only there.
//!
//! Goal space (4 dims): phi(s) = [p, held] with p = the block centre while held (the TCP is 5 mm
//! above it, plus any slip) and the TCP xyz otherwise; g = [sphere centre, 1]; eps = the sphere
//! radius 0.04 m. So ||phi(s) - g|| <= eps is exactly RLBench's "block grasped and inside the
//! success sphere" (for any eps < 1), and HER relabels with tip positions.

use super::Registered;
use crate::env::control::{Script, TcpController};
use crate::env::panda::{self, Panda};
use crate::env::scene::{self, PandaTaskInfo, PreGrasp, TableArea};
use crate::env::{Env, EnvConfig, EnvError, GoalObs, GoalSpace, Task, TaskInfo};
use crate::mujoco::{Data, Model, ObjType};
use crate::rng::Rng;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

pub const NAME: &str = "pick_and_lift";
pub const SCENE: &str = "pick_and_lift.xml";
/// The block's free joint and the success sphere (a mocap body).
const BLOCK: &str = "block";
const SPHERE: &str = "success";
/// The success sphere's radius (RLBench).
pub const EPS: f64 = 0.04;
pub const BLOCK_HALF: f64 = 0.025;
/// Where a reset puts the block.
pub const AREA: TableArea = TableArea {
    low: [0.4, -0.2],
    high: [0.6, 0.2],
    yaw: PI,
};
/// The success sphere's boundary (RLBench samples it in its own boundary, independently of the
/// block): a box over the block's area widened by 0.1 m on every side.
pub const SPHERE_LOW: [f64; 3] = [0.3, -0.3, 0.15];
pub const SPHERE_HIGH: [f64; 3] = [0.7, 0.3, 0.3];
/// Height of the TCP above the block centre in the pre-grasp.
pub const GRASP_HEIGHT: f64 = 0.005;

const INFO: PandaTaskInfo = PandaTaskInfo {
    name: NAME,
    scene: SCENE,
    summary: "lift a block, grasped at the start with the gripper locked closed, into \
              a success sphere above the table",
    extra_obs: &[("block_pos", 3), ("block_quat_wxyz", 4), ("held", 1)],
    goal_dim: 4,
    success_rule: "phi(s) = [p, held] with held = 1 iff both pads touch the block, p = \
                   block centre while held and TCP xyz otherwise; g = [sphere centre, \
                   1]; success when ||phi(s) - g|| <= eps (eps = sphere radius): exactly \
                   RLBench's 'block grasped and inside the sphere'. action[7] is ignored \
                   (gripper locked closed)",
    randomisation: "block uniform in x 0.4..0.6, y -0.2..0.2 m on the table, yaw \
                    -pi..pi; sphere centre uniform in x 0.3..0.7, y -0.3..0.3, height \
                    0.15..0.3 m, independent of the block (RLBench's boundary); pre-grasp: IK to 5 mm above the block centre, gripper \
                    down and normal to a face pair, closed, 0.3 s settling",
    paper_state: (51, "RLBench's low-dimensional state (the paper does not list it); ours keeps the robot, the block's pose and the held flag, holds the sphere only in the goal, and drops joint forces, touch forces and the distractor blocks (our scene has none)"),
    rlbench_success: ("the block grasped and inside the success sphere (r 0.04 m)", None),
};

pub struct PickAndLift {
    model: Model,
    panda: Panda,
    block_qpos: usize,
    block_dof: usize,
    block_geom: usize,
    block_mass: f64,
    sphere_mocap: usize,
    eps: f64,
    /// The desired goal's held dim: 1 from every reset; [`Task::set_goal`] changes it.
    goal_held: f32,
}

/// The grasp yaw for a block at `yaw`: a face-normal direction, folded into [-pi/4, pi/4].
pub fn grasp_yaw(yaw: f64) -> f64 {
    let y = (yaw + FRAC_PI_4).rem_euclid(FRAC_PI_2) - FRAC_PI_4;
    y.clamp(-FRAC_PI_4, FRAC_PI_4)
}

impl PickAndLift {
    pub fn new(cfg: &EnvConfig) -> Result<Self, EnvError> {
        let model = scene::load_scene(SCENE)?;
        let panda = Panda::new(&model)?.with_gripper(cfg.gripper);
        let joint = model.id(ObjType::Joint, BLOCK)?;
        let eps = cfg.eps.unwrap_or(EPS);
        if eps >= 1.0 {
            return Err(EnvError::Invalid(format!(
                "pick_and_lift: eps must be below 1 (the held flag is a goal dimension), got {eps}"
            )));
        }
        Ok(PickAndLift {
            panda,
            block_qpos: model.jnt_qposadr(joint),
            block_dof: model.jnt_dofadr(joint),
            block_geom: model.id(ObjType::Geom, "block")?,
            block_mass: model.body_mass(model.id(ObjType::Body, "block")?),
            sphere_mocap: scene::mocap_of(&model, SPHERE)?,
            model,
            eps,
            goal_held: 1.0,
        })
    }

    fn block_pos(&self, data: &Data) -> [f64; 3] {
        let q = &data.qpos()[self.block_qpos..self.block_qpos + 3];
        [q[0], q[1], q[2]]
    }

    fn block_quat(&self, data: &Data) -> [f64; 4] {
        let q = &data.qpos()[self.block_qpos + 3..self.block_qpos + 7];
        [q[0], q[1], q[2], q[3]]
    }

    fn held(&self, data: &Data) -> bool {
        self.panda.pads_touch(data, self.block_geom)
    }

    fn sphere(&self, data: &Data) -> [f64; 3] {
        scene::mocap_pos(data, self.sphere_mocap)
    }
}

impl Task for PickAndLift {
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
        let place = AREA.draw(rng);
        let sphere = scene::uniform_in_box(rng, &SPHERE_LOW, &SPHERE_HIGH);
        scene::set_mocap_pos(data, self.sphere_mocap, sphere);
        self.goal_held = 1.0;

        // The block at rest on the table.
        let quat = scene::yaw_quat(place.yaw);
        let a = self.block_qpos;
        let qpos = data.qpos_mut();
        qpos[a..a + 3].copy_from_slice(&[place.x, place.y, BLOCK_HALF]);
        qpos[a + 3..a + 7].copy_from_slice(&quat);
        data.qvel_mut()[self.block_dof..self.block_dof + 6].fill(0.0);

        // Pre-grasp: the hand around the block, fingers just open, then close and settle.
        self.panda.set_home(data);
        let grasp = PreGrasp {
            task: NAME,
            pos: [place.x, place.y, BLOCK_HALF + GRASP_HEIGHT],
            rot: panda::down_orientation(grasp_yaw(place.yaw)),
            finger: BLOCK_HALF + 0.002,
            held: self.block_geom,
            target_name: &format!("a block at {place}"),
            held_name: &format!("the block at {place}"),
        };
        grasp.run(&mut self.panda, data)
    }

    /// The gripper stays locked closed; while the block is held its weight is compensated
    /// like the arm's own (no sag under the payload).
    fn apply_action(&mut self, data: &mut Data, action: &[f64]) -> Result<(), EnvError> {
        self.panda.apply_action(data, action, Some(0.0))?;
        if self.held(data) {
            let com = self.block_pos(data);
            self.panda.compensate_payload(data, com, self.block_mass)?;
        }
        Ok(())
    }

    fn observe(&self, data: &Data) -> GoalObs {
        let mut observation = Vec::with_capacity(INFO.obs_dim());
        self.panda.observe_into(data, &mut observation);
        let block = self.block_pos(data);
        observation.extend(scene::f32s(&block));
        observation.extend(scene::f32s(&self.block_quat(data)));
        let sphere = scene::f32s(&self.sphere(data));
        let held = self.held(data);
        observation.push(f32::from(u8::from(held)));
        let p = if held {
            block
        } else {
            self.panda.tcp_pos(data)
        };
        let p = scene::f32s(&p);
        GoalObs {
            observation,
            achieved_goal: vec![p[0], p[1], p[2], f32::from(u8::from(held))],
            desired_goal: vec![sphere[0], sphere[1], sphere[2], self.goal_held],
        }
    }

    fn set_goal(&mut self, data: &mut Data, goal: &[f32]) -> Result<(), EnvError> {
        let sphere = [goal[0], goal[1], goal[2]].map(f64::from);
        scene::set_mocap_pos(data, self.sphere_mocap, sphere);
        self.goal_held = goal[3];
        Ok(())
    }

    fn detect_success(&self, data: &Data) -> bool {
        self.held(data) && scene::distance(&self.block_pos(data), &self.sphere(data)) <= self.eps
    }
}

/// The task's registry entry.
pub const REGISTERED: Registered = Registered {
    name: NAME,
    build: |cfg| Ok(Box::new(PickAndLift::new(cfg)?)),
    oracle: Some(|model| Ok(Box::new(Oracle::bind(model)?))),
};

/// Oracle: keep the grasp orientation and carry the block to the sphere at 20 cm/s.
struct Oracle {
    sphere: usize,
    /// The block's qpos address.
    block: usize,
    /// The TCP orientation at the start of the episode.
    start_rot: [f64; 9],
    /// Block centre minus TCP at the start.
    grasp_offset: [f64; 3],
}

impl Oracle {
    fn bind(model: &Model) -> Result<Self, EnvError> {
        let block = model.id(ObjType::Joint, BLOCK)?;
        Ok(Oracle {
            sphere: scene::mocap_of(model, SPHERE)?,
            block: model.jnt_qposadr(block),
            start_rot: [0.0; 9],
            grasp_offset: [0.0; 3],
        })
    }
}

impl Script for Oracle {
    fn begin(&mut self, ctl: &TcpController, data: &Data) {
        let start_pos = ctl.panda().tcp_pos(data);
        self.start_rot = ctl.panda().tcp_mat(data);
        let block = &data.qpos()[self.block..self.block + 3];
        self.grasp_offset = std::array::from_fn(|i| block[i] - start_pos[i]);
    }

    fn act(&mut self, ctl: &mut TcpController, env: &Env) -> Result<Vec<f32>, EnvError> {
        let data = env.data();
        let sphere = scene::mocap_pos(data, self.sphere);
        let target = std::array::from_fn(|i| sphere[i] - self.grasp_offset[i]);
        ctl.move_tcp(data, target, self.start_rot, 0.2, -1.0)
    }
}
