//! Experiments: run specs, the training run, checkpoints, metrics, saved episodes, sweeps.

pub mod checkpoint;
pub mod config;
pub mod episodes;
pub mod figure;
pub mod grid;
pub mod lock;
pub mod metrics;
pub mod pool;
pub mod replay;
pub mod report;
pub mod rliable;
pub mod run;
pub mod slurm;
pub mod stats;
pub mod status;
pub mod sweep;
