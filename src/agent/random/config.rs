//! `random`'s hyperparameters: none.

use crate::agent::hyperparameters::{HyperError, Hyperparameters};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RandomConfig {}

impl Hyperparameters for RandomConfig {
    fn validate(&self) -> Result<(), HyperError> {
        Ok(())
    }
}
