use clap::{Parser, Subcommand};
use panda_rl::experiment::run;
use panda_rl::{env, mujoco, system};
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
