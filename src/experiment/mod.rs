//! Experiments: run specs, the training run, sweeps, reports and replays (what they store is
//! in [`crate::store`]).

pub mod collapse;
pub mod grid;
pub mod monitor;
pub mod pool;
pub mod remaining;
pub mod replay;
pub mod report;
pub mod rliable;
pub mod run;
pub mod sb3;
pub mod sb3_keys;
pub mod slurm;
pub mod spec;
pub mod stats;
pub mod status;
pub mod survival;
pub mod sweep;
