//! Runs, run folders, sweeps, reports, the pool, the Slurm and SB3 backends: one binary.

#[path = "../common/mod.rs"]
mod common;

mod disk_full;
mod kill_battery;
mod lock_fs;
mod monitor;
mod pool;
mod report_stats;
mod run_folder;
mod run_loop;
mod sb3;
mod sb3_resume;
mod shipped_configs;
mod slurm;
mod slurm_cli;
mod study_resume;
mod sweep;
mod sweep_grid;
mod sweep_hangup;
mod sweep_report;
