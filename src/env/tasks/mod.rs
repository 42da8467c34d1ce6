//! The task registry: one file per task.

mod point_reach;

use super::{mjcf_dir, EnvConfig, EnvError, Task, TaskInfo};
use crate::mujoco::Model;

pub use point_reach::PointReach;

/// Every task name, studies first, debug tasks last.
pub const NAMES: &[&str] = &["point_reach"];

/// Builds a task by name.
pub fn make(name: &str, _cfg: &EnvConfig) -> Result<Box<dyn Task>, EnvError> {
    match name {
        "point_reach" => Ok(Box::new(PointReach::new()?)),
        _ => Err(EnvError::UnknownTask {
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
