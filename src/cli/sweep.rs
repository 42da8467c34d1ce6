//! `runner sweep FILE`: a study's runs trained here (`--jobs` at a time, or detached) or
//! submitted as a Slurm job array.

use super::{emit, note, report, say};
use crate::experiment::slurm::SlurmOptions;
use crate::experiment::{pool, run, sb3, slurm, sweep};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Where the runs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// Child processes on this machine, `jobs` at a time.
    Local,
    /// A Slurm job array, one task per unfinished run.
    Slurm,
}

/// What `runner sweep` was asked.
#[derive(Debug, Clone)]
pub struct SweepArgs {
    /// The sweep file.
    pub file: Option<PathBuf>,
    pub backend: Backend,
    /// Runs at a time (local backend; default: the number of cores).
    pub jobs: Option<usize>,
    pub dry_run: bool,
    /// Output folder (overrides the file's `out`).
    pub out: Option<PathBuf>,
    pub quiet: bool,
    /// Start the sweep again in the background and return.
    pub detach: bool,
    /// This is the background sweep (`--detach` started it).
    pub detached: bool,
    /// The Slurm knobs; `runner` is set to this binary when submitting.
    pub slurm: SlurmOptions,
    /// The Slurm flags given, by name (the local backend refuses them).
    pub slurm_flags: Vec<&'static str>,
    /// Write the array scripts without submitting them.
    pub emit_only: bool,
}

/// Exit code 0: every run finished (or submitted), 3: some stopped or not started, 1: some
/// failed.
pub fn sweep(args: SweepArgs) -> anyhow::Result<ExitCode> {
    let Some(file) = args.file else {
        anyhow::bail!("give a sweep file, e.g. `runner sweep configs/quickstart.yaml`");
    };
    match args.backend {
        Backend::Local => {
            if let Some(flag) = args.slurm_flags.first() {
                anyhow::bail!("{flag} is an option of the Slurm backend: add --backend slurm");
            }
        }
        Backend::Slurm => {
            if args.detach {
                anyhow::bail!(
                    "--detach is an option of the local backend; Slurm jobs outlive the terminal anyway"
                );
            }
            if args.jobs.is_some() {
                anyhow::bail!(
                    "--jobs is an option of the local backend; with Slurm use --array-limit"
                );
            }
        }
    }
    let sw = sweep::Sweep::load(&file, args.out.as_deref())?;
    sw.check_existing()?;
    if args.dry_run {
        emit(&sweep::dry_run_listing(&sw))?;
        return Ok(ExitCode::SUCCESS);
    }
    // SB3 variants need their Python environment: refuse before any run starts.
    if sb3::any_sb3(sw.runs.iter().map(|r| &r.spec)) {
        sb3::preflight()?;
    }
    if args.backend == Backend::Slurm {
        let emit_only = args.emit_only;
        let opts = SlurmOptions {
            runner: std::env::current_exe()?,
            ..args.slurm
        };
        let report = slurm::submit(&sw, &opts, emit_only)?;
        print!("{}", report.describe(&sw));
        return Ok(ExitCode::SUCCESS);
    }
    sw.materialise()?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let log = sw.out.join("sweep.log");
    if args.detach {
        return detach(&file, &sw.out, jobs, &log);
    }
    let stop = run::install_stop_handlers()?;
    let hangup = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGHUP, std::sync::Arc::clone(&hangup))?;
    let opts = pool::PoolOptions {
        jobs,
        progress: !args.quiet && !args.detached,
        stop,
        runner: std::env::current_exe()?,
        grace: pool::stop_grace_from_env(),
        hangup,
        log,
        unattended: args.detached,
    };
    let reports = pool::run_local(&sw, &opts)?;
    emit(&pool::summary_table(&reports))?;
    match report::make_report(&sw.out, None, None) {
        Ok(dir) => say(&format!("report: {}", dir.join("summary.md").display())),
        Err(e) => note(&format!("warning: no report: {e:#}")),
    }
    let failed = reports
        .iter()
        .filter(|r| matches!(r.outcome, pool::RunOutcome::Failed { .. }))
        .count();
    let unfinished = reports
        .iter()
        .filter(|r| {
            matches!(
                r.outcome,
                pool::RunOutcome::Stopped
                    | pool::RunOutcome::NotStarted
                    | pool::RunOutcome::Busy { .. }
                    | pool::RunOutcome::Killed { .. }
            )
        })
        .count();
    if failed > 0 {
        note(&format!(
            "{failed} run(s) failed; the others are unaffected. Rerun the same command to retry."
        ));
        Ok(ExitCode::FAILURE)
    } else if unfinished > 0 {
        note(&format!(
            "stopped: {unfinished} run(s) unfinished; rerun the same command to resume"
        ));
        Ok(ExitCode::from(3))
    } else {
        note(&format!(
            "all {} runs finished: {}",
            reports.len(),
            sw.out.display()
        ));
        Ok(ExitCode::SUCCESS)
    }
}

/// `--detach`: starts this sweep again as a background process in its own process group,
/// its stdout and stderr appended to `log`, and returns.
fn detach(file: &Path, out: &Path, jobs: usize, log: &Path) -> anyhow::Result<ExitCode> {
    use anyhow::Context;
    use std::os::unix::process::CommandExt;
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("cannot open {}", log.display()))?;
    let child = std::process::Command::new(std::env::current_exe()?)
        .process_group(0)
        .arg("sweep")
        .arg(file)
        .arg("--out")
        .arg(out)
        .arg("--jobs")
        .arg(jobs.to_string())
        .arg("--detached")
        .stdin(std::process::Stdio::null())
        .stdout(f.try_clone()?)
        .stderr(f)
        .spawn()
        .context("cannot start the detached sweep")?;
    println!(
        "sweep detached: process {} (stop it with kill -INT {}: its runs checkpoint); \
         progress and the final summary go to {}; `runner sweep status {}` shows the runs",
        child.id(),
        child.id(),
        log.display(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
