//! `random`: uniform actions in [-1, 1]^A, the reference point every learner must beat.

mod config;
mod learner;

pub use config::RandomConfig;
pub use learner::RandomAgent;

use crate::agent::hyperparameters::{parse_as, resolve_as, HyperError};
use crate::agent::Registered;
use crate::agent::{Agent, BuildContext, RunLength};

pub const REGISTERED: Registered = Registered {
    name: "random",
    resolve,
    build,
};

fn resolve(value: &serde_yaml::Value, _run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    resolve_as::<RandomConfig>(value)
}

fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let cfg: RandomConfig = parse_as(value)?;
    Ok(Box::new(RandomAgent::new(cfg, ctx.dims, ctx.seed)))
}
