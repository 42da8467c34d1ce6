use clap::{Parser, Subcommand};
use panda_rl::{bench, env, mujoco, system};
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
    /// Speed measurements, reported as ratios measured in one run.
    Bench {
        #[command(subcommand)]
        target: BenchTarget,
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
            Ok(())
        }
        Command::Tasks => list_tasks(),
        Command::Bench { target } => match target {
            BenchTarget::Env {
                tasks,
                seconds,
                seed,
            } => bench_env(tasks, seconds, seed),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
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
