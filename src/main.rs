//! `runner`: the list of commands and the dispatch to them. Each command's arguments and body
//! live in its file in `panda_rl::cli`.

use clap::{Parser, Subcommand};
use panda_rl::cli;
use panda_rl::store::lock;
use panda_rl::{mujoco, system};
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

/// The commands, in `runner --help`'s order; each one's about text is its struct's doc comment.
#[derive(Subcommand)]
enum Command {
    /// Print the versions a result depends on.
    Versions,
    /// List the tasks: observation and goal sizes, success rule and threshold.
    Tasks,
    Train(cli::train::TrainCommand),
    Sweep(cli::sweep::SweepCommand),
    Replay(cli::replay::ReplayCommand),
    Report(cli::report::ReportCommand),
    CollapseCheck(cli::collapse_check::CollapseCheckCommand),
    Bench(cli::bench::BenchCommand),
    SweepTask(cli::sweep_task::SweepTaskCommand),
}

fn main() -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    // Before anything loads a product: a core this CPU cannot run stops there with SIGILL.
    if let Err(e) = system::check_blas_core() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    system::pin_blas_threads();
    // The long version text costs two `dpkg-query` calls: clap gets it only when it is about to
    // print it (`-V`, `--version`, in any spelling clap accepts), and parses again with it.
    let matches = match Cli::command()
        .version(system::CRATE_VERSION)
        .try_get_matches()
    {
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayVersion => {
            // Leaked once: clap keeps the text for the life of the process.
            let long: &'static str = Box::leak(cli::versions::long_version().into_boxed_str());
            Cli::command().version(long).get_matches()
        }
        parsed => parsed.unwrap_or_else(|e| e.exit()),
    };
    let args = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let Err(e) = mujoco::init() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    if let Some(w) = system::blas_warning() {
        eprintln!("warning: {w}");
    }
    let result = match args.command {
        Command::Versions => cli::versions::versions(),
        Command::Tasks => cli::tasks::tasks(),
        Command::Train(c) => c.run(),
        Command::Sweep(c) => c.run(),
        Command::Replay(c) => c.run(),
        Command::Report(c) => c.run(),
        Command::CollapseCheck(c) => c.run(),
        Command::Bench(c) => c.run(),
        Command::SweepTask(c) => c.run(),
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
