//! The task registry ([`REGISTRY`]): one file per task, each with its oracle, and the helpers
//! they share.

pub mod open_drawer;
pub mod pick_and_lift;
mod point_reach;
pub mod push_button;
pub mod reach_target;
pub mod toilet_seat_down;

use super::oracle::Bind;
use super::{mjcf_dir, EnvConfig, EnvError, Task, TaskInfo};
use crate::mujoco::{Data, Model, ObjType};

pub use open_drawer::OpenDrawer;
pub use pick_and_lift::PickAndLift;
pub use point_reach::PointReach;
pub use push_button::PushButton;
pub use reach_target::ReachTarget;
pub use toilet_seat_down::ToiletSeatDown;

/// A registered task: its name, how to build it and the scripted policy that solves it.
pub struct Registered {
    pub name: &'static str,
    pub build: fn(&EnvConfig) -> Result<Box<dyn Task>, EnvError>,
    /// The task's oracle (debug tasks have none).
    pub oracle: Option<Bind>,
}

/// The task registry: every task, studies first (in the paper's order), debug tasks last. A new
/// task is a new file here defining its `REGISTERED`, plus one line in this list.
pub const REGISTRY: [Registered; 6] = [
    reach_target::REGISTERED,
    push_button::REGISTERED,
    toilet_seat_down::REGISTERED,
    open_drawer::REGISTERED,
    pick_and_lift::REGISTERED,
    point_reach::REGISTERED,
];

/// Every task name, in registry order.
pub const NAMES: &[&str] = &names();

const fn names() -> [&'static str; REGISTRY.len()] {
    let mut out = [""; REGISTRY.len()];
    let mut i = 0;
    while i < out.len() {
        out[i] = REGISTRY[i].name;
        i += 1;
    }
    out
}

/// Builds a task by name.
pub fn make(name: &str, cfg: &EnvConfig) -> Result<Box<dyn Task>, EnvError> {
    match REGISTRY.iter().find(|t| t.name == name) {
        Some(t) => (t.build)(cfg),
        None => Err(EnvError::UnknownTask {
            name: name.to_string(),
            valid: NAMES.join(", "),
        }),
    }
}

/// The description of a task, as `runner tasks` lists it.
pub fn info(name: &str) -> Result<TaskInfo, EnvError> {
    let task = make(name, &EnvConfig::new(name))?;
    Ok(task.info())
}

/// Loads a scene from the MJCF directory.
pub(crate) fn load_scene(file: &str) -> Result<Model, EnvError> {
    Ok(Model::from_xml_file(mjcf_dir().join(file))?)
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

/// Places a mocap body at `pos`, turned by `yaw` about world z.
pub(crate) fn set_mocap(data: &mut Data, mocap: usize, pos: [f64; 3], yaw: f64) {
    data.mocap_pos_mut()[3 * mocap..3 * mocap + 3].copy_from_slice(&pos);
    data.mocap_quat_mut()[4 * mocap..4 * mocap + 4].copy_from_slice(&yaw_quat(yaw));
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
