//! `runner sweep-task SWEEP --index I`: one Slurm array task (hidden; the array script runs it).

use crate::experiment::slurm;
use crate::store::lock;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// One Slurm array task (written into the array script by `runner sweep --backend slurm`):
/// trains the run at grid index INDEX of <out>/sweep.yaml. Exit code 0: done, 3: stopped
/// with a checkpoint.
#[derive(clap::Args)]
#[command(hide = true)]
pub struct SweepTaskCommand {
    /// The sweep folder's copy of the sweep file (<out>/sweep.yaml).
    sweep: PathBuf,
    /// The run's index in the grid ($SLURM_ARRAY_TASK_ID).
    #[arg(long)]
    index: usize,
    /// Refuse to run unless the sweep file has this digest (the one the array was made for).
    #[arg(long)]
    digest: Option<String>,
}

impl SweepTaskCommand {
    pub fn run(&self) -> anyhow::Result<ExitCode> {
        sweep_task(&self.sweep, self.index, self.digest.as_deref())
    }
}

/// Exit code 0: done (or finished already), 3: stopped with a checkpoint, 4: another process
/// holds the run.
pub fn sweep_task(
    sweep_file: &Path,
    index: usize,
    digest: Option<&str>,
) -> anyhow::Result<ExitCode> {
    let outcome = slurm::run_task(sweep_file, index, digest)?;
    match &outcome {
        slurm::TaskOutcome::AlreadyFinished => {
            eprintln!(
                "run {index} of {} is finished already",
                sweep_file.display()
            )
        }
        slurm::TaskOutcome::Busy(holder) => eprintln!(
            "run {index} of {} is being trained by another process ({holder}); leaving it to \
             that one (exit code {})",
            sweep_file.display(),
            lock::BUSY_EXIT_CODE
        ),
        _ => {}
    }
    Ok(ExitCode::from(outcome.exit_code()))
}
