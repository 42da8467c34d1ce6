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
    /// A learner's gradient step, kernels and FLOP rate at the paper's settings (rbf_dqn).
    Agent {
        /// The learner: rbf_dqn.
        learner: String,
        /// Minimum seconds per measurement.
        #[arg(long, default_value_t = 3.0)]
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
            Ok(())
        }
        Command::Tasks => list_tasks(),
        Command::Bench { target } => run_bench(target),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run_bench(target: BenchTarget) -> anyhow::Result<()> {
    match target {
        BenchTarget::Agent { learner, seconds } => bench::agent::run(
            &learner,
            &bench::agent::AgentBenchOptions { seconds },
            &mut std::io::stdout(),
        ),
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
            "{}{}\n  {}\n  observation {} ({}), goal {}, action {}\n  {}\n  eps = {}, {} substeps of {} s per action\n",
            i.name,
            if i.debug { " (debug task)" } else { "" },
            i.summary,
            i.obs_dim,
            layout.join(", "),
            i.goal_dim,
            i.action_dim,
            i.success_rule,
            i.eps,
            i.substeps,
            i.timestep
        );
    }
    Ok(())
}
