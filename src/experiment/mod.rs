//! Experiments: run specs, the training run, checkpoints, metrics, saved episodes, sweeps.

pub mod checkpoint;
