use clap::{Parser, Subcommand};
use panda_rl::{mujoco, system};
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
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Print the versions a result depends on.
    Versions,
}

fn main() -> ExitCode {
    let version = long_version();
    let cli = Cli::parse_from_with_version(version);
    if let Err(e) = mujoco::init() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    if let Some(w) = system::blas_warning() {
        eprintln!("warning: {w}");
    }
    match cli.command {
        Some(Command::Versions) | None => {
            println!("runner {version}");
            ExitCode::SUCCESS
        }
    }
}

trait ParseWithVersion: Sized {
    fn parse_from_with_version(version: &'static str) -> Self;
}

impl ParseWithVersion for Cli {
    fn parse_from_with_version(version: &'static str) -> Self {
        use clap::{CommandFactory, FromArgMatches};
        let cmd = Cli::command().version(version);
        let matches = cmd.get_matches();
        Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
    }
}
