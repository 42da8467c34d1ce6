//! `runner sweep-task SWEEP --index I`: one Slurm array task (hidden; the array script runs it).

use crate::experiment::slurm;
use crate::store::lock;
use std::path::Path;
use std::process::ExitCode;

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
