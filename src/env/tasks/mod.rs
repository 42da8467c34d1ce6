//! The task registry ([`REGISTRY`]): one file per task, each with its oracle's script. What
//! the task files share about their scenes is in `env::scene`; `env::oracle` runs the scripts
//! named here.

pub mod open_drawer;
pub mod pick_and_lift;
mod point_reach;
pub mod push_button;
pub mod reach_target;
pub mod toilet_seat_down;

use super::control::Script;
use super::{EnvConfig, EnvError, Task, TaskInfo};
use crate::mujoco::Model;

pub use open_drawer::OpenDrawer;
pub use pick_and_lift::PickAndLift;
pub use point_reach::PointReach;
pub use push_button::PushButton;
pub use reach_target::ReachTarget;
pub use toilet_seat_down::ToiletSeatDown;

/// Binds a task's script to a model: the registry's oracle entry.
pub type Bind = fn(&Model) -> Result<Box<dyn Script>, EnvError>;

/// A registered task: its name, how to build it and the scripted policy that solves it.
pub struct Registered {
    pub name: &'static str,
    pub build: fn(&EnvConfig) -> Result<Box<dyn Task>, EnvError>,
    /// The task's oracle (debug tasks have none).
    pub oracle: Option<Bind>,
}

/// The task registry: every task, studies first (in the paper's order), debug tasks last. A new
/// task is a new file here defining its `REGISTERED` (its `mod` line above), plus one line in
/// this list (and the length of the array).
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
