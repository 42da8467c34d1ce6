//! Experiments: run specs, the training run, checkpoints, metrics, saved episodes, sweeps.

pub mod checkpoint;
pub mod config;
pub mod episodes;
pub mod metrics;
pub mod run;
