//! `runner replay RUN`: a run's saved episodes re-simulated and checked bit for bit, listed,
//! or one rendered to a GIF.

use super::emit;
use crate::experiment::replay;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// What `runner replay` was asked.
#[derive(Debug, Clone)]
pub struct ReplayArgs<'a> {
    pub run: &'a Path,
    /// Only saved episode N.
    pub episode: Option<usize>,
    /// List the saved episodes instead.
    pub list: bool,
    /// Render the episode (needs `episode`) to this GIF.
    pub render: Option<PathBuf>,
    /// Also write each rendered frame as PNG into this folder.
    pub frames: Option<PathBuf>,
    /// Camera to render from (default: the scene's `task` camera).
    pub camera: Option<String>,
    /// Replay even if the MJCF files changed since the run.
    pub force: bool,
}

/// Exit code 0 when every replayed episode matched, 1 otherwise.
pub fn replay(a: ReplayArgs) -> anyhow::Result<ExitCode> {
    let ReplayArgs {
        run: run_dir,
        episode,
        list,
        render,
        frames,
        camera,
        force,
    } = a;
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
