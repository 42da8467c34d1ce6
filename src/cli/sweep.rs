//! `runner sweep FILE`: a study's runs trained here (`--jobs` at a time, or detached) or
//! submitted as a Slurm job array.

use super::{emit, note, report, say};
use crate::experiment::slurm::SlurmOptions;
use crate::experiment::{pool, run, sb3, slurm, sweep};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Run a study: expand a sweep file into run folders <out>/<task>/<variant>/seed<k>/ and
/// train them here or as a Slurm job array (--backend slurm); rerunning resumes (finished
/// runs are skipped).
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepCommand {
    #[command(subcommand)]
    pub action: Option<SweepAction>,
    /// The sweep file (YAML), e.g. configs/quickstart.yaml.
    pub file: Option<PathBuf>,
    /// Where the runs run.
    #[arg(long, value_enum, default_value = "local")]
    pub backend: Backend,
    /// Runs at a time (default: the number of cores; local backend).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print the grid, the folders and the number of runs; start nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Output folder (overrides the file's `out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
    /// Run in the background without a display (local backend): the sweep survives the
    /// terminal and logs progress and its final summary to <out>/sweep.log. (Without it, a
    /// hung-up terminal, SIGHUP, switches a running sweep to the same.)
    #[arg(long, conflicts_with = "dry_run")]
    pub detach: bool,
    /// The detached sweep itself (started by --detach; stdout and stderr are the log).
    #[arg(long, hide = true)]
    pub detached: bool,
    #[command(flatten)]
    pub slurm: SlurmArgs,
}

#[derive(clap::Subcommand)]
pub enum SweepAction {
    Status(super::sweep_status::SweepStatusCommand),
}

/// Where the runs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// Child processes on this machine, --jobs at a time.
    Local,
    /// A Slurm job array, one task per unfinished run.
    Slurm,
}

// No doc comment: clap would take it for the sweep command's about.
#[derive(clap::Args)]
pub struct SlurmArgs {
    /// Partition to submit to.
    #[arg(long, help_heading = "Slurm backend")]
    pub partition: Option<String>,
    /// Time limit per run, in a Slurm format (MM, HH:MM:SS, D-HH:MM, ...).
    #[arg(long, help_heading = "Slurm backend")]
    pub time: Option<String>,
    /// CPUs per run [default: 1].
    #[arg(long, help_heading = "Slurm backend")]
    pub cpus_per_task: Option<usize>,
    /// Memory per run, e.g. 4G.
    #[arg(long, help_heading = "Slurm backend")]
    pub mem: Option<String>,
    /// At most this many runs of the array at once (%K).
    #[arg(long, help_heading = "Slurm backend")]
    pub array_limit: Option<usize>,
    /// Warn a run this many seconds before its time limit, so that it checkpoints and requeues
    /// [default: 300].
    #[arg(long, help_heading = "Slurm backend")]
    pub warn_seconds: Option<u64>,
    /// An extra #SBATCH line, e.g. --sbatch-line=--account=rl (repeatable).
    #[arg(
        long = "sbatch-line",
        help_heading = "Slurm backend",
        allow_hyphen_values = true
    )]
    pub sbatch_lines: Vec<String>,
    /// Job name [default: the sweep's name].
    #[arg(long, help_heading = "Slurm backend")]
    pub job_name: Option<String>,
    /// Write <out>/slurm/array.sbatch without submitting it.
    #[arg(long, help_heading = "Slurm backend")]
    pub emit_only: bool,
}

impl SlurmArgs {
    /// The options given, by flag name (the local backend refuses them).
    fn given(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        let mut note = |set: bool, name: &'static str| {
            if set {
                v.push(name);
            }
        };
        note(self.partition.is_some(), "--partition");
        note(self.time.is_some(), "--time");
        note(self.cpus_per_task.is_some(), "--cpus-per-task");
        note(self.mem.is_some(), "--mem");
        note(self.array_limit.is_some(), "--array-limit");
        note(self.warn_seconds.is_some(), "--warn-seconds");
        note(!self.sbatch_lines.is_empty(), "--sbatch-line");
        note(self.job_name.is_some(), "--job-name");
        note(self.emit_only, "--emit-only");
        v
    }

    /// The knobs given, for submitting with this binary as the runner.
    fn options(self) -> anyhow::Result<SlurmOptions> {
        let mut o = SlurmOptions::new(std::env::current_exe()?);
        o.partition = self.partition;
        o.time = self.time;
        o.cpus_per_task = self.cpus_per_task.unwrap_or(1);
        o.mem = self.mem;
        o.array_limit = self.array_limit;
        o.warn_seconds = self.warn_seconds.unwrap_or(slurm::DEFAULT_WARN_SECONDS);
        o.sbatch_lines = self.sbatch_lines;
        o.job_name = self.job_name;
        Ok(o)
    }
}

impl SweepCommand {
    /// `runner sweep FILE` or `runner sweep status FOLDER`.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        match self.action {
            Some(SweepAction::Status(status)) => status.run(),
            None => sweep(self),
        }
    }
}

/// Exit code 0: every run finished (or submitted), 3: some stopped or not started, 1: some
/// failed.
pub fn sweep(args: SweepCommand) -> anyhow::Result<ExitCode> {
    let Some(file) = args.file.clone() else {
        anyhow::bail!("give a sweep file, e.g. `runner sweep configs/quickstart.yaml`");
    };
    check_backend_options(&args)?;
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
        let emit_only = args.slurm.emit_only;
        let report = slurm::submit(&sw, &args.slurm.options()?, emit_only)?;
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
    let reports = run_local(&sw, &args, jobs, log)?;
    Ok(finish(&sw, &reports))
}

/// Refuses the options of the other backend.
fn check_backend_options(args: &SweepCommand) -> anyhow::Result<()> {
    match args.backend {
        Backend::Local => {
            if let Some(flag) = args.slurm.given().first() {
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
    Ok(())
}

/// Trains the sweep's runs as child processes here, `jobs` at a time, until they end or a
/// stop signal; a hung-up terminal switches the display to `log`.
fn run_local(
    sw: &sweep::Sweep,
    args: &SweepCommand,
    jobs: usize,
    log: PathBuf,
) -> anyhow::Result<Vec<pool::RunReport>> {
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
    let reports = pool::run_local(sw, &opts)?;
    emit(&pool::summary_table(&reports))?;
    Ok(reports)
}

/// After a local sweep: the report, then what happened and the exit code.
fn finish(sw: &sweep::Sweep, reports: &[pool::RunReport]) -> ExitCode {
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
        ExitCode::FAILURE
    } else if unfinished > 0 {
        note(&format!(
            "stopped: {unfinished} run(s) unfinished; rerun the same command to resume"
        ));
        ExitCode::from(3)
    } else {
        note(&format!(
            "all {} runs finished: {}",
            reports.len(),
            sw.out.display()
        ));
        ExitCode::SUCCESS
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
