//! `runner train`: one run from its folder or a run spec file, resumed from its checkpoint.

use crate::experiment::run;
use crate::system;
use std::path::Path;
use std::process::ExitCode;

/// What `runner train` was asked.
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
    let opts = run::TrainOptions {
        progress: !a.quiet,
        until: a.until,
        stop: Some(stop),
        restart: a.restart,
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
