//! `runner replay RUN`: a run's saved episodes re-simulated and checked bit for bit, listed,
//! or one rendered to a GIF.

use super::emit;
use crate::experiment::replay;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Re-simulate a run's saved episodes and verify them bit for bit; optionally render one.
/// Exit code 0 when every replayed episode matched.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayCommand {
    /// The run folder.
    pub run: PathBuf,
    /// Replay only saved episode N (see --list).
    #[arg(long, conflicts_with = "all")]
    pub episode: Option<usize>,
    /// Replay every saved episode (the default).
    #[arg(long)]
    pub all: bool,
    /// List the saved episodes and exit.
    #[arg(long)]
    pub list: bool,
    /// Render the episode (needs --episode) to this GIF, offscreen through EGL.
    #[arg(long, requires = "episode")]
    pub render: Option<PathBuf>,
    /// Also write each rendered frame as PNG into this folder.
    #[arg(long, requires = "render")]
    pub frames: Option<PathBuf>,
    /// Camera to render from (default: the scene's `task` camera, framing the task; others:
    /// `overview`).
    #[arg(long, requires = "render")]
    pub camera: Option<String>,
    /// Replay even if the MJCF files changed since the run.
    #[arg(long)]
    pub force: bool,
}

impl ReplayCommand {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        replay(self)
    }
}

/// Exit code 0 when every replayed episode matched, 1 otherwise.
pub fn replay(a: ReplayCommand) -> anyhow::Result<ExitCode> {
    let ReplayCommand {
        run,
        episode,
        all: _,
        list,
        render,
        frames,
        camera,
        force,
    } = a;
    let run_dir: &Path = &run;
    if list {
        let (_, eps) = replay::open(run_dir, true)?;
        let mut text = String::new();
        for (i, e) in eps.iter().enumerate() {
            text += &format!(
                "#{i:<4} {:<36} seed {:<20} {:>3} steps  success {}\n",
                e.label(),
                e.seed,
                e.steps(),
                e.success
            );
        }
        emit(&text)?;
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
