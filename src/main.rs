use clap::{Args, Parser, Subcommand};
use panda_rl::experiment::{pool, replay, report, run, sweep};
use panda_rl::{bench, env, mujoco, system};
use std::path::PathBuf;
use std::process::ExitCode;

fn long_version() -> &'static str {
    let v = system::versions();
    let s = format!(
        "{} (git {})\nMuJoCo {}\nLibTorch {}\nBLAS {}",
        v.panda_rl, v.git_commit, v.mujoco, v.libtorch, v.blas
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
    /// folder's checkpoint if there is one. Exit code 0: done, 3: stopped with a checkpoint.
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
    },
    /// Run a study: expand a sweep file into run folders <out>/<task>/<variant>/seed<k>/ and
    /// train them; rerunning resumes (finished runs are skipped).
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
        /// Camera to render from (default: the scene's first camera).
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
    },
    /// Speed measurements, reported as ratios measured in one run.
    Bench {
        #[command(subcommand)]
        target: BenchTarget,
    },
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    /// The sweep file (YAML), e.g. configs/quickstart.yaml.
    file: Option<PathBuf>,
    /// Runs at a time (default: the number of cores).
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
    /// A learner's gradient steps per second at its default settings and its FLOP rate as a
    /// fraction of the machine's matmul rate, measured in the same run (td3, sac, ppo).
    Agent {
        /// The learner: td3, sac or ppo.
        learner: String,
        /// Minimum seconds per measurement.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Task whose observation, goal and action sizes the networks get.
        #[arg(long, default_value = "push_button")]
        task: String,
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
        } => train(&path, out.as_deref(), until, threads, quiet),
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
        Command::Report { folder } => make_report(&folder).map(|dir| {
            println!("report: {}", dir.join("summary.md").display());
            ExitCode::SUCCESS
        }),
        Command::Bench { target } => run_bench(target),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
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
) -> anyhow::Result<ExitCode> {
    system::configure_torch_threads(threads);
    let dir = run::prepare(path, out)?;
    let stop = run::install_stop_handlers()?;
    let opts = run::TrainOptions {
        progress: !quiet,
        until,
        stop: Some(stop),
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
        print!("{}", sweep::status_table(&sweep));
        return Ok(ExitCode::SUCCESS);
    }
    let Some(file) = args.file else {
        anyhow::bail!("give a sweep file, e.g. `runner sweep configs/quickstart.yaml`");
    };
    let sw = sweep::Sweep::load(&file, args.out.as_deref())?;
    sw.check_existing()?;
    if args.dry_run {
        print!("{}", sweep::dry_run_listing(&sw));
        return Ok(ExitCode::SUCCESS);
    }
    sw.materialise()?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let stop = run::install_stop_handlers()?;
    let opts = pool::PoolOptions {
        jobs,
        progress: !args.quiet,
        stop,
        runner: std::env::current_exe()?,
    };
    let reports = pool::run_local(&sw, &opts)?;
    print!("{}", pool::summary_table(&reports));
    match make_report(&sw.out) {
        Ok(dir) => println!("report: {}", dir.join("summary.md").display()),
        Err(e) => eprintln!("warning: no report: {e:#}"),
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
                pool::RunOutcome::Stopped | pool::RunOutcome::NotStarted
            )
        })
        .count();
    if failed > 0 {
        eprintln!(
            "{failed} run(s) failed; the others are unaffected. Rerun the same command to retry."
        );
        Ok(ExitCode::FAILURE)
    } else if unfinished > 0 {
        eprintln!("stopped: {unfinished} run(s) unfinished; rerun the same command to resume");
        Ok(ExitCode::from(3))
    } else {
        eprintln!("all {} runs finished: {}", reports.len(), sw.out.display());
        Ok(ExitCode::SUCCESS)
    }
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
        for (i, e) in eps.iter().enumerate() {
            println!(
                "#{i:<4} {:<36} seed {:<20} {:>3} steps  success {}",
                e.label(),
                e.seed,
                e.steps(),
                e.success
            );
        }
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

fn make_report(folder: &std::path::Path) -> anyhow::Result<PathBuf> {
    let sweep_file = folder.join("sweep.yaml");
    if !sweep_file.exists() {
        anyhow::bail!(
            "{} is not a sweep folder (no sweep.yaml; `runner sweep` writes one)",
            folder.display()
        );
    }
    let sw = sweep::Sweep::load(&sweep_file, Some(folder))?;
    let r = report::build(&sw)?;
    report::write(&r, folder)
}

fn run_bench(target: BenchTarget) -> anyhow::Result<ExitCode> {
    match target {
        BenchTarget::Env {
            tasks,
            seconds,
            seed,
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
        BenchTarget::Agent {
            learner,
            seconds,
            task,
        } => bench::baselines::run(
            &learner,
            &bench::baselines::BaselineBenchOptions { seconds, task },
            &mut std::io::stdout(),
        )
        .map(|()| ExitCode::SUCCESS),
    }
}

fn list_tasks() -> anyhow::Result<()> {
    for name in env::tasks::NAMES {
        let i = env::tasks::info(name)?;
        let layout: Vec<String> = i
            .observation_layout
            .iter()
            .map(|(f, n)| format!("{f} {n}"))
            .collect();
        println!(
            "{}{}\n  {}\n  observation {} ({}), goal {}, action {}\n  reset: {}\n  {}\n  eps = {}, {} substeps of {} s per action\n",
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
    Ok(())
}

fn bench_env(tasks: Vec<String>, seconds: f64, seed: u64) -> anyhow::Result<()> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        anyhow::bail!("--seconds must be a non-negative number, got {seconds}");
    }
    let tasks = if tasks.is_empty() {
        let mut study = Vec::new();
        for name in env::tasks::NAMES {
            if !env::tasks::info(name)?.debug {
                study.push(name.to_string());
            }
        }
        study
    } else {
        tasks
    };
    bench::env::run(&tasks, seconds, seed)?;
    Ok(())
}
