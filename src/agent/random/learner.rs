//! The random agent: one stream of uniform actions, nothing learned.

use super::config::RandomConfig;
use crate::agent::{Agent, Dims, Transition, UpdateStats};
use crate::env::GoalObs;
use crate::rng::{stream, Rng};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use crate::store::codec::{Dec, Enc};
use rand::Rng as _;

pub struct RandomAgent {
    dims: Dims,
    rng: Rng,
}

impl RandomAgent {
    pub fn new(_cfg: RandomConfig, dims: Dims, seed: u64) -> Self {
        RandomAgent {
            dims,
            rng: stream(seed, "random-actions", 0),
        }
    }
}

impl Agent for RandomAgent {
    fn act(&mut self, _obs: &GoalObs, _explore: bool) -> Vec<f32> {
        (0..self.dims.action)
            .map(|_| self.rng.gen_range(-1.0f32..=1.0))
            .collect()
    }

    fn observe(&mut self, _t: &Transition) -> anyhow::Result<UpdateStats> {
        Ok(UpdateStats::default())
    }

    fn end_episode(&mut self, _episode: u64) -> anyhow::Result<UpdateStats> {
        Ok(UpdateStats::default())
    }

    fn exploration(&self) -> f64 {
        1.0
    }

    fn save(&self, ck: &mut Checkpoint) {
        let mut e = Enc::new();
        e.bytes(&serde_json::to_vec(&self.rng).expect("rng serialises"));
        ck.put("agent.random", e.finish());
    }

    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let bytes = ck.get("agent.random")?;
        let err = |reason: String| CheckpointError::Section {
            section: "agent.random".into(),
            reason,
        };
        let mut d = Dec::new(bytes, "agent.random");
        self.rng =
            serde_json::from_slice(d.bytes().map_err(err)?).map_err(|e| err(e.to_string()))?;
        d.finish().map_err(err)
    }
}
