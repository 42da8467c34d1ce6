//! `runner train`: one run from its folder or a run spec file, resumed from its checkpoint.

use crate::experiment::run;
use crate::system;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Train one run from its folder (holding run.yaml) or a run spec file; resumes from the
/// folder's checkpoint if there is one. Exit code 0: done, 3: stopped with a checkpoint,
/// 4: busy (another process holds the run folder), 1: failed.
#[derive(clap::Args)]
pub struct TrainCommand {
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
}

impl TrainCommand {
    pub fn run(&self) -> anyhow::Result<ExitCode> {
        train(&TrainArgs {
            path: &self.path,
            out: self.out.as_deref(),
            until: self.until,
            threads: self.threads,
            quiet: self.quiet,
            restart: self.restart,
        })
    }
}

/// What `runner train` was asked, borrowed (for calling it in-process).
#[derive(Debug, Clone)]
pub struct TrainArgs<'a> {
    /// Run folder, or a run spec YAML file.
    pub path: &'a Path,
    /// Run folder for a spec file elsewhere.
    pub out: Option<&'a Path>,
    /// Stop with a checkpoint after this training episode.
    pub until: Option<u64>,
    /// LibTorch intra-op threads (default 1, or `$PANDA_RL_TORCH_THREADS`).
    pub threads: Option<usize>,
    pub quiet: bool,
    /// Start over when the folder holds logs but no checkpoint.
    pub restart: bool,
}

/// Exit code 0: done, 3: stopped with a checkpoint.
pub fn train(a: &TrainArgs) -> anyhow::Result<ExitCode> {
    system::configure_torch_threads(a.threads);
    let dir = run::prepare(a.path, a.out)?;
    let stop = run::install_stop_handlers()?;
    // A hung-up terminal (a dropped SSH session) stops the run with a checkpoint, as SIGTERM
    // does, instead of killing it between checkpoints.
    signal_hook::flag::register(signal_hook::consts::SIGHUP, std::sync::Arc::clone(&stop))?;
    let opts = run::TrainOptions {
        progress: !a.quiet,
        until: a.until,
        stop: Some(stop),
        restart: a.restart,
    };
    match crate::experiment::sb3::train_any(&dir, &opts)? {
        run::Outcome::Done => {
            say(&format!("done: {}", dir.display()));
            Ok(ExitCode::SUCCESS)
        }
        run::Outcome::Stopped { episode } => {
            say(&format!(
                "stopped after episode {episode} with a checkpoint; run the same command to resume"
            ));
            Ok(ExitCode::from(3))
        }
    }
}

/// A last line on stderr, which may be a terminal that has hung up: a failed write is ignored
/// (`eprintln!` would panic and turn exit code 3 into 101).
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}
