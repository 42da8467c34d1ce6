//! `runner`: the command-line definition and the dispatch to the command bodies in
//! `panda_rl::cli`.

use clap::{Args, Parser, Subcommand};
use panda_rl::cli::{self, sweep::Backend as SweepBackend};
use panda_rl::experiment::slurm;
use panda_rl::store::lock;
use panda_rl::{bench, mujoco, system};
use std::path::PathBuf;
use std::process::ExitCode;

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
    /// Replay the collapse warning over finished runs (<folder>/<task>/<variant>/seed<k>):
    /// collapses flagged, how early, and runs flagged that did not collapse, per factor.
    CollapseCheck {
        /// Sweep folders.
        #[arg(required = true)]
        folders: Vec<PathBuf>,
        /// Loss growth factors to try (repeatable; default 1.5, 2, 3, 5).
        #[arg(long = "factor")]
        factors: Vec<f64>,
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

    /// The knobs given (the runner binary is set when submitting).
    fn options(self) -> slurm::SlurmOptions {
        let mut o = slurm::SlurmOptions::new(PathBuf::new());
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
        /// td3, sac: stable-baselines3's gradient steps/s measured on this machine
        /// (scripts/bench_sb3.sh measures it and passes it); the bench prints our ratio to it
        /// beside the goal (>= 1.5x).
        #[arg(long)]
        sb3_steps_per_second: Option<f64>,
        /// rbf_dqn, td3, sac, cqn, decqn or all: the gradient step at the sizes the CPU
        /// studies run (configs/cpu_study.yaml, CQN and DecQN as configs/long_her.yaml), its
        /// layer products' share of the f32 matmul rate (goal >= 75%) and alone, and a training
        /// episode's time split into env, acting, sampling and updates.
        #[arg(long)]
        study_sizes: bool,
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
    system::pin_blas_threads();
    // Leaked once: clap keeps the text for the life of the process.
    let long_version: &'static str = Box::leak(cli::versions::long_version().into_boxed_str());
    let matches = Cli::command().version(long_version).get_matches();
    let args = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let Err(e) = mujoco::init() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    if let Some(w) = system::blas_warning() {
        eprintln!("warning: {w}");
    }
    let result = match args.command {
        Command::Versions => cli::versions::versions(long_version),
        Command::Tasks => cli::tasks::tasks(),
        Command::Train {
            path,
            out,
            until,
            threads,
            quiet,
            restart,
        } => cli::train::train(&cli::train::TrainArgs {
            path: &path,
            out: out.as_deref(),
            until,
            threads,
            quiet,
            restart,
        }),
        Command::Sweep(args) => match args.action {
            Some(SweepAction::Status { folder }) => cli::sweep_status::sweep_status(&folder),
            None => cli::sweep::sweep(cli::sweep::SweepArgs {
                file: args.file,
                backend: match args.backend {
                    Backend::Local => SweepBackend::Local,
                    Backend::Slurm => SweepBackend::Slurm,
                },
                jobs: args.jobs,
                dry_run: args.dry_run,
                out: args.out,
                quiet: args.quiet,
                detach: args.detach,
                detached: args.detached,
                slurm_flags: args.slurm.given(),
                emit_only: args.slurm.emit_only,
                slurm: args.slurm.options(),
            }),
        },
        Command::Replay {
            run,
            episode,
            all: _,
            list,
            render,
            frames,
            camera,
            force,
        } => cli::replay::replay(cli::replay::ReplayArgs {
            run: &run,
            episode,
            list,
            render,
            frames,
            camera,
            force,
        }),
        Command::Report {
            folder,
            resamples,
            bootstrap_seed,
        } => cli::report::report(&folder, resamples, bootstrap_seed),
        Command::CollapseCheck { folders, factors } => {
            let factors = if factors.is_empty() {
                vec![1.5, 2.0, 3.0, 5.0]
            } else {
                factors
            };
            cli::collapse_check::collapse_check(&folders, &factors)
        }
        Command::Bench { target } => match target {
            BenchTarget::Agent {
                learner,
                seconds,
                task,
                small,
                sb3_steps_per_second,
                study_sizes,
            } => cli::bench::bench_agent(
                &learner,
                seconds,
                task,
                small,
                sb3_steps_per_second,
                study_sizes,
            ),
            BenchTarget::Env {
                resets: Some(n),
                tasks,
                seed,
                ..
            } => cli::bench::bench_resets(tasks, n, seed),
            BenchTarget::Env {
                tasks,
                seconds,
                seed,
                resets: None,
            } => cli::bench::bench_env(tasks, seconds, seed),
            BenchTarget::Buffer {
                task,
                capacity,
                batch,
                episode_steps,
                seconds,
            } => cli::bench::bench_buffer(&bench::buffer::BufferBench {
                task,
                capacity,
                batch,
                episode_steps,
                seconds,
            }),
        },
        Command::SweepTask {
            sweep,
            index,
            digest,
        } => cli::sweep_task::sweep_task(&sweep, index, digest.as_deref()),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            if lock::is_busy(&e) {
                // Another process holds the run: distinct from a failure and from "done".
                return ExitCode::from(lock::BUSY_EXIT_CODE);
            }
            ExitCode::FAILURE
        }
    }
}
