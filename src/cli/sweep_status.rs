//! `runner sweep status FOLDER`: per-run state of a sweep folder, with the scheduler's view
//! of the runs' tasks when the sweep was submitted to Slurm.

use super::emit;
use crate::experiment::{slurm, status, sweep};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Per-run state of a sweep folder.
#[derive(clap::Args)]
pub struct SweepStatusCommand {
    /// The sweep's output folder.
    folder: PathBuf,
}

impl SweepStatusCommand {
    pub fn run(&self) -> anyhow::Result<ExitCode> {
        sweep_status(&self.folder)
    }
}

pub fn sweep_status(folder: &Path) -> anyhow::Result<ExitCode> {
    let sweep = sweep::Sweep::load_to_read(&folder.join("sweep.yaml"), Some(folder))?;
    // Only a sweep submitted to Slurm has a submission ledger; without one squeue is not asked.
    let text = match slurm::sweep_queue(&sweep) {
        None => status::status_table(&sweep, None),
        Some((queue, note)) => status::status_table(&sweep, queue.as_ref()) + &note,
    };
    emit(&text)?;
    Ok(ExitCode::SUCCESS)
}
