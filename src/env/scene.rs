//! What the task files share about their scenes: loading one from the MJCF directory, mocap
//! bodies (lookup, position, yaw), random placement, the deterministic pre-grasp, the camera a
//! render uses, and the [`TaskInfo`] of a Panda task.
//!
//! Placement draws come from the task's generator in a fixed order ([`uniform_in_box`]: one draw
//! per dimension, x first; [`TableArea::draw`]: x, y, then the yaw): a reset's bytes depend on
//! it, so a task keeps its draws in the order it made them.

use super::panda::{Panda, ACTION_DIM, ROBOT_OBS_DIM, ROBOT_OBS_LAYOUT, SUBSTEPS};
use super::{mjcf_dir, EnvError, TaskInfo};
use crate::mujoco::{Data, Model, ObjType};
use crate::rng::Rng;
use rand::Rng as _;
use std::fmt;

/// Loads a scene from the MJCF directory.
pub(crate) fn load_scene(file: &str) -> Result<Model, EnvError> {
    let dir = mjcf_dir();
    if !dir.is_dir() {
        // A binary copied away from its checkout, or whose checkout was removed.
        let whose = if std::env::var_os("PANDA_RL_MJCF_DIR").is_some() {
            "PANDA_RL_MJCF_DIR names it"
        } else {
            "without PANDA_RL_MJCF_DIR the binary reads the mjcf/ of the checkout it was \
             built in"
        };
        return Err(EnvError::Invalid(format!(
            "cannot load MJCF {}: the MJCF directory {} does not exist ({whose}); set \
             PANDA_RL_MJCF_DIR to the mjcf/ of a checkout of the binary's commit",
            dir.join(file).display(),
            dir.display()
        )));
    }
    Ok(Model::from_xml_file(dir.join(file))?)
}

/// The camera every Panda scene defines to frame its task.
pub const TASK_CAMERA: &str = "task";

/// The camera a render uses by default: the scene's [`TASK_CAMERA`] (framing the task's action),
/// else its first camera.
pub fn default_camera(model: &Model) -> Option<String> {
    match model.id(ObjType::Camera, TASK_CAMERA) {
        Ok(_) => Some(TASK_CAMERA.to_string()),
        Err(_) => model.name(ObjType::Camera, 0),
    }
}

/// The mocap index of a named mocap body.
pub fn mocap_of(model: &Model, body: &str) -> Result<usize, EnvError> {
    let id = model.id(ObjType::Body, body)?;
    model.body_mocapid(id).ok_or_else(|| {
        EnvError::Invalid(format!(
            "{}: body '{body}' must be a mocap body",
            model.source()
        ))
    })
}

pub fn mocap_pos(data: &Data, mocap: usize) -> [f64; 3] {
    let p = &data.mocap_pos()[3 * mocap..3 * mocap + 3];
    [p[0], p[1], p[2]]
}

/// Moves a mocap body to `pos` (its orientation stays).
pub(crate) fn set_mocap_pos(data: &mut Data, mocap: usize, pos: [f64; 3]) {
    data.mocap_pos_mut()[3 * mocap..3 * mocap + 3].copy_from_slice(&pos);
}

/// Places a mocap body at `pos`, turned by `yaw` about world z.
pub(crate) fn set_mocap(data: &mut Data, mocap: usize, pos: [f64; 3], yaw: f64) {
    set_mocap_pos(data, mocap, pos);
    data.mocap_quat_mut()[4 * mocap..4 * mocap + 4].copy_from_slice(&yaw_quat(yaw));
}

/// The yaw of a mocap body whose orientation is a rotation about z.
pub(crate) fn mocap_yaw(data: &Data, mocap: usize) -> f64 {
    let q = &data.mocap_quat()[4 * mocap..4 * mocap + 4];
    2.0 * q[3].atan2(q[0])
}

/// Appends a mocap body's position (3) and quaternion (4, w x y z) to an observation.
pub(crate) fn push_mocap_pose(data: &Data, mocap: usize, out: &mut Vec<f32>) {
    out.extend(
        data.mocap_pos()[3 * mocap..3 * mocap + 3]
            .iter()
            .map(|&v| v as f32),
    );
    out.extend(
        data.mocap_quat()[4 * mocap..4 * mocap + 4]
            .iter()
            .map(|&v| v as f32),
    );
}

/// Unit quaternion (w, x, y, z) of a rotation by `yaw` about z.
pub(crate) fn yaw_quat(yaw: f64) -> [f64; 4] {
    let (s, c) = (0.5 * yaw).sin_cos();
    [c, 0.0, 0.0, s]
}

pub fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    d.sqrt()
}

pub(crate) fn f32s<const N: usize>(v: &[f64; N]) -> [f32; N] {
    v.map(|x| x as f32)
}

/// A point uniform in the box [low, high): one draw per dimension, in order.
pub(crate) fn uniform_in_box<const N: usize>(
    rng: &mut Rng,
    low: &[f64; N],
    high: &[f64; N],
) -> [f64; N] {
    std::array::from_fn(|i| rng.gen_range(low[i]..high[i]))
}

/// Where a reset may put an object on the table: x and y uniform in the box [low, high) (m,
/// base frame), the yaw about world z uniform in [-yaw, yaw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableArea {
    pub low: [f64; 2],
    pub high: [f64; 2],
    pub yaw: f64,
}

/// A place drawn from a [`TableArea`]. Displayed as `(x, y), yaw z`, as placement errors name it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePlace {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl TableArea {
    /// Three draws from `rng`: x, y, then the yaw.
    pub fn draw(&self, rng: &mut Rng) -> TablePlace {
        let [x, y] = uniform_in_box(rng, &self.low, &self.high);
        let yaw = rng.gen_range(-self.yaw..self.yaw);
        TablePlace { x, y, yaw }
    }
}

impl TablePlace {
    /// Puts a mocap body there, its frame on the table top (z = 0).
    pub fn set_mocap(&self, data: &mut Data, mocap: usize) {
        set_mocap(data, mocap, [self.x, self.y, 0.0], self.yaw);
    }
}

impl fmt::Display for TablePlace {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "({}, {}), yaw {}", self.x, self.y, self.yaw)
    }
}

/// Settling after a pre-grasp, in control periods (0.3 s).
pub const SETTLE_ACTIONS: usize = 6;

/// A deterministic pre-grasp, not counted as agent steps: IK puts the TCP at `pos` with
/// orientation `rot`, the fingers just open at `finger`; then the gripper closes and the scene
/// settles for [`SETTLE_ACTIONS`]; the clock restarts at 0.
pub(crate) struct PreGrasp<'a> {
    pub task: &'static str,
    pub pos: [f64; 3],
    pub rot: [f64; 9],
    pub finger: f64,
    /// The geom both pads must touch afterwards.
    pub held: usize,
    /// For the errors: what IK aimed at ("a block at (x, y), yaw z") and what is then not held.
    pub target_name: &'a str,
    pub held_name: &'a str,
}

impl PreGrasp<'_> {
    /// Runs the pre-grasp from the arm's current configuration; an IK that does not converge
    /// or a geom not held is an [`EnvError::Placement`] (the env retries the reset).
    pub fn run(&self, panda: &mut Panda, data: &mut Data) -> Result<(), EnvError> {
        let (pos_err, rot_err) = panda.solve_ik(data, self.pos, self.rot, 100)?;
        if pos_err > 1e-3 || rot_err > 1e-2 {
            return Err(EnvError::Placement(format!(
                "{}: pre-grasp IK did not converge ({pos_err} m, {rot_err} rad) for {}",
                self.task, self.target_name
            )));
        }
        let q = panda.joint_pos(data);
        panda.set_configuration(data, &q, self.finger);
        panda.set_gripper_target(data, 0.0);
        data.forward()?;
        panda.settle(data, SETTLE_ACTIONS)?;
        data.set_time(0.0);
        if !panda.pads_touch(data, self.held) {
            return Err(EnvError::Placement(format!(
                "{}: pre-grasp failed, {} is not held",
                self.task, self.held_name
            )));
        }
        Ok(())
    }
}

/// What a Panda study task says about itself: its [`TaskInfo`] but for the physics timestep
/// (the scene's) and eps (the run's), and what every Panda task shares (the robot part of the
/// observation first, the 8-dim action, [`SUBSTEPS`]).
pub(crate) struct PandaTaskInfo {
    pub name: &'static str,
    pub scene: &'static str,
    pub summary: &'static str,
    /// The observation after the robot part ([`ROBOT_OBS_LAYOUT`]).
    pub extra_obs: &'static [(&'static str, usize)],
    pub goal_dim: usize,
    pub success_rule: &'static str,
    pub randomisation: &'static str,
    pub paper_state: (usize, &'static str),
    pub rlbench_success: (&'static str, Option<&'static str>),
}

impl PandaTaskInfo {
    /// The observation's size: the robot part and the extra fields.
    pub const fn obs_dim(&self) -> usize {
        let mut n = ROBOT_OBS_DIM;
        let mut i = 0;
        while i < self.extra_obs.len() {
            n += self.extra_obs[i].1;
            i += 1;
        }
        n
    }

    pub fn task_info(&self, model: &Model, eps: f64) -> TaskInfo {
        let mut layout = ROBOT_OBS_LAYOUT.to_vec();
        layout.extend_from_slice(self.extra_obs);
        TaskInfo {
            name: self.name,
            summary: self.summary,
            obs_dim: self.obs_dim(),
            goal_dim: self.goal_dim,
            action_dim: ACTION_DIM,
            observation_layout: layout,
            success_rule: self.success_rule.into(),
            randomisation: self.randomisation.into(),
            eps,
            substeps: SUBSTEPS,
            timestep: model.timestep(),
            debug: false,
            scene: self.scene,
            paper_state: Some(self.paper_state),
            rlbench_success: self.rlbench_success,
        }
    }
}
