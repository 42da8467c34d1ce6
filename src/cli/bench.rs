//! `runner bench agent|blas|env|buffer`: speed measurements, reported as ratios measured in one run.

use crate::{bench, env};
use std::process::ExitCode;

/// Speed measurements, reported as ratios measured in one run.
#[derive(clap::Args)]
pub struct BenchCommand {
    #[command(subcommand)]
    target: BenchTarget,
}

#[derive(clap::Subcommand)]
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
    /// The OpenBLAS core this process runs on (forced by OPENBLAS_CORETYPE or picked by
    /// OpenBLAS), its f32 matmul rate, and its products at the learners' shapes checked against
    /// an f64 reference (fails outside the bound of a correct f32 product).
    /// scripts/bench-blas-cores.sh compares the cores this CPU can run.
    Blas {
        /// Minimum seconds for the rate.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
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

impl BenchCommand {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        match self.target {
            BenchTarget::Agent {
                learner,
                seconds,
                task,
                small,
                sb3_steps_per_second,
                study_sizes,
            } => bench_agent(
                &learner,
                seconds,
                task,
                small,
                sb3_steps_per_second,
                study_sizes,
            ),
            BenchTarget::Blas { seconds } => {
                bench::blas::run(seconds, &mut std::io::stdout()).map(|()| ExitCode::SUCCESS)
            }
            BenchTarget::Env {
                resets: Some(n),
                tasks,
                seed,
                ..
            } => bench_resets(tasks, n, seed),
            BenchTarget::Env {
                tasks,
                seconds,
                seed,
                resets: None,
            } => bench_env(tasks, seconds, seed),
            BenchTarget::Buffer {
                task,
                capacity,
                batch,
                episode_steps,
                seconds,
            } => bench_buffer(&bench::buffer::BufferBench {
                task,
                capacity,
                batch,
                episode_steps,
                seconds,
            }),
        }
    }
}

/// `runner bench agent LEARNER`.
/// `small`: rbf_dqn at small sizes (a quick check that every figure is produced).
/// `sb3`: stable-baselines3's gradient steps/s for td3 and sac (the goal's reference).
/// `study_sizes`: the off-policy learners at the CPU studies' sizes (`learner` may be `all`).
pub fn bench_agent(
    learner: &str,
    seconds: f64,
    task: Option<String>,
    small: bool,
    sb3: Option<f64>,
    study_sizes: bool,
) -> anyhow::Result<ExitCode> {
    if study_sizes {
        if small || sb3.is_some() || task.is_some() {
            anyhow::bail!("--study-sizes takes no --small, --task or --sb3-steps-per-second");
        }
        return bench::study::run(learner, seconds, &mut std::io::stdout())
            .map(|()| ExitCode::SUCCESS);
    }
    agent(learner, seconds, task, small, sb3).map(|()| ExitCode::SUCCESS)
}

fn agent(
    learner: &str,
    seconds: f64,
    task: Option<String>,
    small: bool,
    sb3: Option<f64>,
) -> anyhow::Result<()> {
    let out = &mut std::io::stdout();
    if small && learner != "rbf_dqn" {
        anyhow::bail!("--small applies to rbf_dqn");
    }
    if sb3.is_some() && !matches!(learner, "td3" | "sac") {
        anyhow::bail!("--sb3-steps-per-second applies to td3 and sac");
    }
    if bench::baselines::LEARNERS.contains(&learner) {
        let mut opts = bench::baselines::BaselineBenchOptions {
            seconds,
            sb3_steps_per_second: sb3,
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

/// `runner bench env --resets N`: N resets per task over consecutive seeds.
pub fn bench_resets(tasks: Vec<String>, n: u64, seed: u64) -> anyhow::Result<ExitCode> {
    if n == 0 {
        anyhow::bail!("--resets must be at least 1");
    }
    bench::env::run_resets(&study_or(tasks)?, n, seed)?;
    Ok(ExitCode::SUCCESS)
}

/// `runner bench env`: env steps/s against raw substeps/s.
pub fn bench_env(tasks: Vec<String>, seconds: f64, seed: u64) -> anyhow::Result<ExitCode> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        anyhow::bail!("--seconds must be a non-negative number, got {seconds}");
    }
    bench::env::run(&study_or(tasks)?, seconds, seed)?;
    Ok(ExitCode::SUCCESS)
}

/// `runner bench buffer`.
pub fn bench_buffer(b: &bench::buffer::BufferBench) -> anyhow::Result<ExitCode> {
    bench::buffer::run(b).map(|()| ExitCode::SUCCESS)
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
