//! The array task's entry point, `runner sweep-task`: an array index mapped to its run
//! through the sweep file and trained as `runner train` trains it.

use super::ledger::sweep_digest;
use crate::experiment::run;
use crate::experiment::spec::RunSpec;
use crate::experiment::sweep::{GridRun, Sweep};
use crate::store::run_folder::RunDir;
use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::Path;

/// What one array task did.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskOutcome {
    Done,
    /// The run was finished before the task started.
    AlreadyFinished,
    /// Another process holds the run folder's lock (its description).
    Busy(String),
    /// Stopped by a signal with a checkpoint; a requeued or resubmitted task resumes.
    Stopped {
        episode: u64,
    },
}

impl TaskOutcome {
    /// 0: nothing left to do here, 3: stopped with a checkpoint, 4: another process holds
    /// the run (Slurm shows the task FAILED, not COMPLETED, while the run is unfinished).
    pub fn exit_code(&self) -> u8 {
        match self {
            TaskOutcome::Stopped { .. } => 3,
            TaskOutcome::Busy(_) => crate::store::lock::BUSY_EXIT_CODE,
            _ => 0,
        }
    }
}

/// A line for the task's Slurm log (stderr, unless `main` prints it anyway) and `train.log`.
fn log_line(dir: &Path, text: &str, to_stderr: bool) {
    if to_stderr {
        eprintln!("{text}");
    }
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(RunDir::new(dir).log())
    {
        let _ = writeln!(f, "{text}");
    }
}

/// `runner sweep-task <out>/sweep.yaml --index <i>`: maps the array index to its run through the
/// sweep file and trains it like `runner train` (exit codes 0 / 3 / 1). `digest`, when given,
/// must match the sweep file (the file the array was submitted with).
pub fn run_task(sweep_file: &Path, index: usize, digest: Option<&str>) -> Result<TaskOutcome> {
    // Stop requests count from the first moment; the run checks them before its first episode.
    let stop = run::install_stop_handlers()?;
    let bytes = std::fs::read(sweep_file)
        .with_context(|| format!("cannot read sweep file {}", sweep_file.display()))?;
    if let Some(want) = digest {
        let have = sweep_digest(&bytes);
        if have != want {
            bail!(
                "{} changed since this array was submitted (digest {have}, the job expects {want}), \
                 so index {index} may name another run now: refusing to train; \
                 submit the sweep again with `runner sweep <file> --backend slurm`",
                sweep_file.display()
            );
        }
    }
    let out = sweep_file.parent().unwrap_or(Path::new("."));
    let text = String::from_utf8(bytes)
        .with_context(|| format!("{} is not UTF-8 text", sweep_file.display()))?;
    let sweep = Sweep::parse(
        &text,
        &sweep_file.display().to_string(),
        sweep_file,
        Some(out),
    )?;
    let n = sweep.runs.len();
    let Some(run) = sweep.runs.get(index) else {
        bail!(
            "array index {index} is outside the grid of {} (its {n} runs have indices 0 to {})",
            sweep_file.display(),
            n.saturating_sub(1)
        );
    };
    prepare_folder(run)?;

    let me = crate::store::run_folder::holder_description();
    if Sweep::is_finished(run) {
        return Ok(TaskOutcome::AlreadyFinished);
    }
    let from = Sweep::run_state(run).map_or(0, |s| s.episode);
    log_line(
        &run.dir,
        &format!(
            "{me}: array index {index} -> {} {} seed {} ({}), {}",
            run.spec.task,
            run.spec.variant,
            run.spec.seed,
            run.dir.display(),
            if from > 0 {
                format!("resuming after episode {from}")
            } else {
                "starting".into()
            }
        ),
        true,
    );
    crate::system::configure_torch_threads(None);
    let opts = run::TrainOptions {
        progress: false,
        until: None,
        stop: Some(stop),
        restart: false,
    };
    let result = crate::experiment::sb3::train_any(&run.dir, &opts);
    if let Some(e) = result.as_ref().err() {
        let holder = if let Some(busy) = e.downcast_ref::<crate::store::lock::RunBusy>() {
            Some(busy.holder.clone())
        } else {
            e.downcast_ref::<crate::store::lock::LockLost>()
                .map(|l| format!("lost the lock: train.lock {}", l.now))
        };
        if let Some(holder) = holder {
            log_line(
                &run.dir,
                &format!(
                    "{me}: left the run to {holder} (exit code {})",
                    crate::store::lock::BUSY_EXIT_CODE
                ),
                false,
            );
            return Ok(TaskOutcome::Busy(holder));
        }
    }
    let line = match &result {
        Ok(run::Outcome::Done) => format!("{me}: done: {}", run.dir.display()),
        Ok(run::Outcome::Stopped { episode }) => format!(
            "{me}: stopped after episode {episode} with a checkpoint (a requeued or resubmitted task resumes)"
        ),
        Err(e) => format!("{me}: error: {e:#}"),
    };
    // `main` prints an error itself.
    log_line(&run.dir, &line, result.is_ok());
    Ok(match result? {
        run::Outcome::Done => TaskOutcome::Done,
        run::Outcome::Stopped { episode } => TaskOutcome::Stopped { episode },
    })
}

/// Writes a missing `run.yaml`; refuses a folder that holds another spec.
fn prepare_folder(run: &GridRun) -> Result<()> {
    let p = RunDir::new(&run.dir).spec();
    if crate::store::files::present(&p)? {
        let existing = RunSpec::load(&p)?;
        if existing != run.spec {
            bail!(
                "{} holds a different run spec than the sweep file gives for this index; refusing to touch it",
                p.display()
            );
        }
        return Ok(());
    }
    std::fs::create_dir_all(&run.dir)
        .with_context(|| format!("cannot create {}", run.dir.display()))?;
    crate::store::files::write_atomic(&p, run.spec.to_yaml().as_bytes())
        .with_context(|| format!("cannot write {}", p.display()))
}
