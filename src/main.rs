use clap::{Args, Parser, Subcommand};
use panda_rl::experiment::{pool, replay, report, run, slurm, sweep};
use panda_rl::{bench, env, mujoco, system};
use std::path::PathBuf;
use std::process::ExitCode;

fn long_version() -> &'static str {
    let v = system::versions();
    let s = format!(
        "{} (git {})\nMuJoCo {}\nLibTorch {}\nBLAS {}\nCPU {}",
        v.panda_rl, v.git_commit, v.mujoco, v.libtorch, v.blas, v.cpu
    );
    Box::leak(s.into_boxed_str())
}

#[derive(Parser)]
#[command(
    name = "runner",
    about = "panda-rl: RL experiments on Franka Panda tasks in MuJoCo 2.2"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the versions a result depends on.
    Versions,
    /// List the tasks: observation and goal sizes, success rule and threshold.
    Tasks,
    /// Train one run from its folder (holding run.yaml) or a run spec file; resumes from the
    /// folder's checkpoint if there is one. Exit code 0: done, 3: stopped with a checkpoint,
    /// 4: busy (another process holds the run folder), 1: failed.
    Train {
        /// Run folder, or a run spec YAML file (its folder becomes the run folder).
        path: PathBuf,
        /// Run folder to use for a spec file elsewhere.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Stop with a checkpoint after this training episode.
        #[arg(long)]
        until: Option<u64>,
        /// LibTorch intra-op threads (default 1, or $PANDA_RL_TORCH_THREADS).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Start over at episode 0 when the folder holds logs but no checkpoint (deletes them).
        #[arg(long)]
        restart: bool,
    },
    /// Run a study: expand a sweep file into run folders <out>/<task>/<variant>/seed<k>/ and
    /// train them here or as a Slurm job array (--backend slurm); rerunning resumes (finished
    /// runs are skipped).
    Sweep(SweepArgs),
    /// Re-simulate a run's saved episodes and verify them bit for bit; optionally render one.
    /// Exit code 0 when every replayed episode matched.
    Replay {
        /// The run folder.
        run: PathBuf,
        /// Replay only saved episode N (see --list).
        #[arg(long, conflicts_with = "all")]
        episode: Option<usize>,
        /// Replay every saved episode (the default).
        #[arg(long)]
        all: bool,
        /// List the saved episodes and exit.
        #[arg(long)]
        list: bool,
        /// Render the episode (needs --episode) to this GIF, offscreen through EGL.
        #[arg(long, requires = "episode")]
        render: Option<PathBuf>,
        /// Also write each rendered frame as PNG into this folder.
        #[arg(long, requires = "render")]
        frames: Option<PathBuf>,
        /// Camera to render from (default: the scene's `task` camera, framing the task; others:
        /// `overview`).
        #[arg(long, requires = "render")]
        camera: Option<String>,
        /// Replay even if the MJCF files changed since the run.
        #[arg(long)]
        force: bool,
    },
    /// Turn a sweep folder into curves with 95% intervals, tables and figures (in <folder>/report/).
    Report {
        /// The sweep's output folder (it holds sweep.yaml).
        folder: PathBuf,
        /// Bootstrap resamples for the aggregate statistics' intervals (default: the sweep
        /// file's report.resamples, else 10000).
        #[arg(long)]
        resamples: Option<usize>,
        /// Seed of the bootstrap (default: the sweep file's report.bootstrap_seed, else 0).
        #[arg(long)]
        bootstrap_seed: Option<u64>,
    },
    /// Speed measurements, reported as ratios measured in one run.
    Bench {
        #[command(subcommand)]
        target: BenchTarget,
    },
    /// One Slurm array task (written into the array script by `runner sweep --backend slurm`):
    /// trains the run at grid index INDEX of <out>/sweep.yaml. Exit code 0: done, 3: stopped
    /// with a checkpoint.
    #[command(hide = true)]
    SweepTask {
        /// The sweep folder's copy of the sweep file (<out>/sweep.yaml).
        sweep: PathBuf,
        /// The run's index in the grid ($SLURM_ARRAY_TASK_ID).
        #[arg(long)]
        index: usize,
        /// Refuse to run unless the sweep file has this digest (the one the array was made for).
        #[arg(long)]
        digest: Option<String>,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    /// Child processes on this machine, --jobs at a time.
    Local,
    /// A Slurm job array, one task per unfinished run.
    Slurm,
}

#[derive(Args)]
struct SlurmArgs {
    /// Partition to submit to.
    #[arg(long, help_heading = "Slurm backend")]
    partition: Option<String>,
    /// Time limit per run, in a Slurm format (MM, HH:MM:SS, D-HH:MM, ...).
    #[arg(long, help_heading = "Slurm backend")]
    time: Option<String>,
    /// CPUs per run [default: 1].
    #[arg(long, help_heading = "Slurm backend")]
    cpus_per_task: Option<usize>,
    /// Memory per run, e.g. 4G.
    #[arg(long, help_heading = "Slurm backend")]
    mem: Option<String>,
    /// At most this many runs of the array at once (%K).
    #[arg(long, help_heading = "Slurm backend")]
    array_limit: Option<usize>,
    /// Warn a run this many seconds before its time limit, so that it checkpoints and requeues
    /// [default: 300].
    #[arg(long, help_heading = "Slurm backend")]
    warn_seconds: Option<u64>,
    /// An extra #SBATCH line, e.g. --sbatch-line=--account=rl (repeatable).
    #[arg(
        long = "sbatch-line",
        help_heading = "Slurm backend",
        allow_hyphen_values = true
    )]
    sbatch_lines: Vec<String>,
    /// Job name [default: the sweep's name].
    #[arg(long, help_heading = "Slurm backend")]
    job_name: Option<String>,
    /// Write <out>/slurm/array.sbatch without submitting it.
    #[arg(long, help_heading = "Slurm backend")]
    emit_only: bool,
}

impl SlurmArgs {
    /// The options given, by flag name.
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

    fn options(self, runner: PathBuf) -> slurm::SlurmOptions {
        let mut o = slurm::SlurmOptions::new(runner);
        o.partition = self.partition;
        o.time = self.time;
        o.cpus_per_task = self.cpus_per_task.unwrap_or(1);
        o.mem = self.mem;
        o.array_limit = self.array_limit;
        o.warn_seconds = self.warn_seconds.unwrap_or(slurm::DEFAULT_WARN_SECONDS);
        o.sbatch_lines = self.sbatch_lines;
        o.job_name = self.job_name;
        o
    }
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    /// The sweep file (YAML), e.g. configs/quickstart.yaml.
    file: Option<PathBuf>,
    /// Where the runs run.
    #[arg(long, value_enum, default_value = "local")]
    backend: Backend,
    /// Runs at a time (default: the number of cores; local backend).
    #[arg(long)]
    jobs: Option<usize>,
    /// Print the grid, the folders and the number of runs; start nothing.
    #[arg(long)]
    dry_run: bool,
    /// Output folder (overrides the file's `out`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
    /// Run in the background without a display (local backend): the sweep survives the
    /// terminal and logs progress and its final summary to <out>/sweep.log. (Without it, a
    /// hung-up terminal, SIGHUP, switches a running sweep to the same.)
    #[arg(long, conflicts_with = "dry_run")]
    detach: bool,
    /// The detached sweep itself (started by --detach; stdout and stderr are the log).
    #[arg(long, hide = true)]
    detached: bool,
    #[command(flatten)]
    slurm: SlurmArgs,
}

#[derive(Subcommand)]
enum SweepAction {
    /// Per-run state of a sweep folder.
    Status {
        /// The sweep's output folder.
        folder: PathBuf,
    },
}

#[derive(Subcommand)]
enum BenchTarget {
    /// A learner's gradient step and FLOP rate against the machine's matmul rate, measured in
    /// the same run: rbf_dqn at the paper's settings (with its kernels), td3, sac and ppo at
    /// their defaults.
    Agent {
        /// The learner: rbf_dqn, cqn, td3, sac or ppo.
        learner: String,
        /// Minimum seconds per measurement.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// td3, sac, ppo: the task whose observation, goal and action sizes the networks get
        /// (default push_button).
        #[arg(long)]
        task: Option<String>,
        /// rbf_dqn: small networks and batches instead of the paper's settings (a quick check
        /// that every figure is produced; the goals are for the paper's settings).
        #[arg(long)]
        small: bool,
    },
    /// Env steps/s against the raw mj_step substeps/s of the same episode (the env's overhead).
    Env {
        /// Tasks to measure (repeatable); default: every study task.
        #[arg(long = "task")]
        tasks: Vec<String>,
        /// Seconds per task (at least 3 rounds are run).
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Seed of the episode and its random actions.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Instead: N resets per task over consecutive seeds from --seed (resets/s, retries).
        #[arg(long, value_name = "N")]
        resets: Option<u64>,
    },
    /// Replay buffer: bytes per transition of every task's layout, and microseconds per
    /// sampled batch from a full buffer (uniform, PER, PER + HER).
    Buffer {
        /// Task whose layout the sampling runs use (default: the first task).
        #[arg(long)]
        task: Option<String>,
        #[arg(long, default_value_t = 500_000)]
        capacity: usize,
        #[arg(long, default_value_t = 256)]
        batch: usize,
        /// Steps per synthetic episode.
        #[arg(long, default_value_t = 200)]
        episode_steps: u64,
        /// Minimum seconds per timing.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
}

fn main() -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    let matches = Cli::command().version(long_version()).get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let Err(e) = mujoco::init() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    if let Some(w) = system::blas_warning() {
        eprintln!("warning: {w}");
    }
    let result = match cli.command {
        Command::Versions => {
            println!("runner {}", long_version());
            Ok(ExitCode::SUCCESS)
        }
        Command::Tasks => list_tasks().map(|()| ExitCode::SUCCESS),
        Command::Train {
            path,
            out,
            until,
            threads,
            quiet,
            restart,
        } => train(&path, out.as_deref(), until, threads, quiet, restart),
        Command::Sweep(args) => run_sweep(args),
        Command::Replay {
            run,
            episode,
            all: _,
            list,
            render,
            frames,
            camera,
            force,
        } => replay_cmd(&run, episode, list, render, frames, camera, force),
        Command::Report {
            folder,
            resamples,
            bootstrap_seed,
        } => make_report(&folder, resamples, bootstrap_seed).map(|dir| {
            println!("report: {}", dir.join("summary.md").display());
            ExitCode::SUCCESS
        }),
        Command::Bench { target } => run_bench(target),
        Command::SweepTask {
            sweep,
            index,
            digest,
        } => sweep_task(&sweep, index, digest.as_deref()),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            if panda_rl::experiment::lock::is_busy(&e) {
                // Another process holds the run: distinct from a failure and from "done".
                return ExitCode::from(panda_rl::experiment::lock::BUSY_EXIT_CODE);
            }
            ExitCode::FAILURE
        }
    }
}

fn train(
    path: &std::path::Path,
    out: Option<&std::path::Path>,
    until: Option<u64>,
    threads: Option<usize>,
    quiet: bool,
    restart: bool,
) -> anyhow::Result<ExitCode> {
    system::configure_torch_threads(threads);
    let dir = run::prepare(path, out)?;
    let stop = run::install_stop_handlers()?;
    let opts = run::TrainOptions {
        progress: !quiet,
        until,
        stop: Some(stop),
        restart,
    };
    match run::train(&dir, &opts)? {
        run::Outcome::Done => {
            eprintln!("done: {}", dir.display());
            Ok(ExitCode::SUCCESS)
        }
        run::Outcome::Stopped { episode } => {
            eprintln!(
                "stopped after episode {episode} with a checkpoint; run the same command to resume"
            );
            Ok(ExitCode::from(3))
        }
    }
}

fn run_sweep(args: SweepArgs) -> anyhow::Result<ExitCode> {
    if let Some(SweepAction::Status { folder }) = args.action {
        let sweep = sweep::Sweep::load(&folder.join("sweep.yaml"), Some(&folder))?;
        emit(&slurm::status_table(&sweep))?;
        return Ok(ExitCode::SUCCESS);
    }
    let Some(file) = args.file else {
        anyhow::bail!("give a sweep file, e.g. `runner sweep configs/quickstart.yaml`");
    };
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
    let sw = sweep::Sweep::load(&file, args.out.as_deref())?;
    sw.check_existing()?;
    if args.dry_run {
        emit(&sweep::dry_run_listing(&sw))?;
        return Ok(ExitCode::SUCCESS);
    }
    if args.backend == Backend::Slurm {
        let emit_only = args.slurm.emit_only;
        let opts = args.slurm.options(std::env::current_exe()?);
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
    match make_report(&sw.out, None, None) {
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

/// A line on stdout that never fails the sweep (the terminal may be gone).
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{line}");
}

/// A line on stderr that never fails the sweep.
fn note(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// `--detach`: starts this sweep again as a background process in its own process group,
/// its stdout and stderr appended to `log`, and returns.
fn detach(
    file: &std::path::Path,
    out: &std::path::Path,
    jobs: usize,
    log: &std::path::Path,
) -> anyhow::Result<ExitCode> {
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

fn sweep_task(
    sweep_file: &std::path::Path,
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
            panda_rl::experiment::lock::BUSY_EXIT_CODE
        ),
        _ => {}
    }
    Ok(ExitCode::from(outcome.exit_code()))
}

fn replay_cmd(
    run_dir: &std::path::Path,
    episode: Option<usize>,
    list: bool,
    render: Option<PathBuf>,
    frames: Option<PathBuf>,
    camera: Option<String>,
    force: bool,
) -> anyhow::Result<ExitCode> {
    if list {
        let (_, eps) = replay::open(run_dir, true)?;
        let mut text = String::new();
        for (i, e) in eps.iter().enumerate() {
            text += &format!(
                "#{i:<4} {:<36} seed {:<20} {:>3} steps  success {}\n",
                e.label(),
                e.seed,
                e.steps(),
                e.success
            );
        }
        emit(&text)?;
        return Ok(ExitCode::SUCCESS);
    }
    let results = if let Some(gif) = render {
        let (mut env, eps) = replay::open(run_dir, force)?;
        let i = episode.expect("clap requires --episode with --render");
        let Some(ep) = eps.get(i) else {
            anyhow::bail!(
                "episode {i} does not exist: the run saved {} episodes",
                eps.len()
            );
        };
        let target = replay::RenderTarget {
            gif: gif.clone(),
            frames,
            camera,
        };
        let (verdict, n) = replay::render_episode(&mut env, ep, &target)?;
        println!("rendered {n} frames to {}", gif.display());
        vec![replay::Replayed {
            index: i,
            episode: ep.clone(),
            verdict,
        }]
    } else {
        replay::replay_run(run_dir, episode, force)?
    };
    let mut bad = 0;
    for r in &results {
        println!("{}", replay::describe(r));
        bad += (r.verdict != replay::Verdict::Identical) as usize;
    }
    println!(
        "{} of {} episodes identical",
        results.len() - bad,
        results.len()
    );
    Ok(if bad == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn make_report(
    folder: &std::path::Path,
    resamples: Option<usize>,
    bootstrap_seed: Option<u64>,
) -> anyhow::Result<PathBuf> {
    let sweep_file = folder.join("sweep.yaml");
    if !sweep_file.exists() {
        anyhow::bail!(
            "{} is not a sweep folder (no sweep.yaml; `runner sweep` writes one)",
            folder.display()
        );
    }
    let mut sw = sweep::Sweep::load(&sweep_file, Some(folder))?;
    if let Some(n) = resamples {
        if !(1..=sweep::MAX_RESAMPLES).contains(&n) {
            anyhow::bail!(
                "--resamples: must be between 1 and {}, got {n}",
                sweep::MAX_RESAMPLES
            );
        }
        sw.spec.report.resamples = n;
    }
    if let Some(s) = bootstrap_seed {
        sw.spec.report.bootstrap_seed = s;
    }
    let r = report::build(&sw)?;
    for note in r.runs.iter().flat_map(|x| &x.notes) {
        eprintln!("note: {note}");
    }
    report::write(&r, folder)
}

fn run_bench(target: BenchTarget) -> anyhow::Result<ExitCode> {
    match target {
        BenchTarget::Agent {
            learner,
            seconds,
            task,
            small,
        } => bench_agent(&learner, seconds, task, small).map(|()| ExitCode::SUCCESS),
        BenchTarget::Env {
            resets: Some(n),
            tasks,
            seed,
            ..
        } => bench_resets(tasks, n, seed).map(|()| ExitCode::SUCCESS),
        BenchTarget::Env {
            tasks,
            seconds,
            seed,
            resets: None,
        } => bench_env(tasks, seconds, seed).map(|()| ExitCode::SUCCESS),
        BenchTarget::Buffer {
            task,
            capacity,
            batch,
            episode_steps,
            seconds,
        } => bench::buffer::run(&bench::buffer::BufferBench {
            task,
            capacity,
            batch,
            episode_steps,
            seconds,
        })
        .map(|()| ExitCode::SUCCESS),
    }
}

fn bench_agent(
    learner: &str,
    seconds: f64,
    task: Option<String>,
    small: bool,
) -> anyhow::Result<()> {
    let out = &mut std::io::stdout();
    if small && learner != "rbf_dqn" {
        anyhow::bail!("--small applies to rbf_dqn");
    }
    if bench::baselines::LEARNERS.contains(&learner) {
        let mut opts = bench::baselines::BaselineBenchOptions {
            seconds,
            ..Default::default()
        };
        if let Some(task) = task {
            opts.task = task;
        }
        return bench::baselines::run(learner, &opts, out);
    }
    if bench::agent::LEARNERS.contains(&learner) && task.is_some() {
        anyhow::bail!(
            "--task applies to {}",
            bench::baselines::LEARNERS.join(", ")
        );
    }
    if !bench::agent::LEARNERS.contains(&learner) {
        anyhow::bail!(
            "unknown learner '{learner}' for `bench agent`; known: {}, {}",
            bench::agent::LEARNERS.join(", "),
            bench::baselines::LEARNERS.join(", ")
        );
    }
    bench::agent::run(
        learner,
        &bench::agent::AgentBenchOptions { seconds, small },
        out,
    )
}

/// Writes to stdout; a closed pipe (`runner tasks | head`) is not an error.
fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

fn list_tasks() -> anyhow::Result<()> {
    let mut text = String::new();
    for name in env::tasks::NAMES {
        let i = env::tasks::info(name)?;
        let layout: Vec<String> = i
            .observation_layout
            .iter()
            .map(|(f, n)| format!("{f} {n}"))
            .collect();
        let paper = match i.paper_state {
            Some((n, what)) => format!(
                "\n  state: ours {} (observation {} + goal {}), the paper's {n}: {what}",
                i.obs_dim + i.goal_dim,
                i.obs_dim,
                i.goal_dim
            ),
            None => String::new(),
        };
        let (rlbench, differs) = i.rlbench_success;
        let rlbench = if i.debug {
            String::new()
        } else {
            format!(
                "\n  RLBench's success: {rlbench}{}",
                differs.map_or_else(|| " (exactly ours)".to_string(), |d| format!("; {d}"))
            )
        };
        text += &format!(
            "{}{}\n  {}\n  observation {} ({}), goal {}, action {}{paper}\n  reset: {}\n  {}{rlbench}\n  eps = {} (the success test and HER's relabelling tolerance: one goal test), {} substeps of {} s per action\n\n",
            i.name,
            if i.debug { " (debug task)" } else { "" },
            i.summary,
            i.obs_dim,
            layout.join(", "),
            i.goal_dim,
            i.action_dim,
            i.randomisation,
            i.success_rule,
            i.eps,
            i.substeps,
            i.timestep
        );
    }
    emit(&text)
}

fn bench_resets(tasks: Vec<String>, n: u64, seed: u64) -> anyhow::Result<()> {
    if n == 0 {
        anyhow::bail!("--resets must be at least 1");
    }
    bench::env::run_resets(&study_or(tasks)?, n, seed)?;
    Ok(())
}

fn bench_env(tasks: Vec<String>, seconds: f64, seed: u64) -> anyhow::Result<()> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        anyhow::bail!("--seconds must be a non-negative number, got {seconds}");
    }
    bench::env::run(&study_or(tasks)?, seconds, seed)?;
    Ok(())
}

/// The given tasks, or every study task.
fn study_or(tasks: Vec<String>) -> anyhow::Result<Vec<String>> {
    Ok(if tasks.is_empty() {
        let mut study = Vec::new();
        for name in env::tasks::NAMES {
            if !env::tasks::info(name)?.debug {
                study.push(name.to_string());
            }
        }
        study
    } else {
        tasks
    })
}
