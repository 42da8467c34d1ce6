//! `runner replay <run folder>`: re-simulates saved episodes from their initial state with their
//! actions, on the MJCF the run used, and checks every step's state digest.

use super::spec::RunSpec;
use crate::env::mjcf::{describe_mjcf_change, mjcf_hashes};
use crate::env::scene::default_camera;
use crate::env::Env;
use crate::store::episodes::{read_episodes, SavedEpisode};
use crate::store::run_folder::{RunDir, Session};
use anyhow::{bail, Context, Result};
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Identical,
    /// The reset from the recorded seed did not give the recorded initial state.
    ResetDiffers,
    Diverged {
        /// First step (1-based) whose digest differs.
        step: usize,
        /// Goal-space distance between recorded and replayed achieved goals at that step and at
        /// the last step.
        distance_at_step: f64,
        distance_at_end: f64,
        recorded_success: bool,
        replayed_success: bool,
    },
}

#[derive(Debug, Clone)]
pub struct Replayed {
    pub index: usize,
    pub episode: SavedEpisode,
    pub verdict: Verdict,
}

/// How the MJCF files differ from what any session of the run recorded, if they do.
pub fn changed_mjcf(rd: &RunDir, scene: &str) -> Result<Option<String>> {
    let sessions: Vec<Session> = serde_json::from_slice(
        &std::fs::read(rd.versions())
            .with_context(|| format!("cannot read {}", rd.versions().display()))?,
    )
    .with_context(|| format!("{} is corrupt", rd.versions().display()))?;
    if sessions.is_empty() {
        bail!("{} records no session", rd.versions().display());
    }
    let now = mjcf_hashes(scene);
    Ok(sessions
        .iter()
        .find(|s| s.mjcf != now)
        .map(|s| describe_mjcf_change(&s.mjcf, &now)))
}

fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Re-simulates one episode; `on_step` sees the env after reset and after every step.
pub fn replay_episode(
    env: &mut Env,
    ep: &SavedEpisode,
    mut on_step: impl FnMut(&Env) -> Result<()>,
) -> Result<Verdict> {
    env.reset(ep.seed)?;
    let reset_ok = env.state_digest() == ep.initial_state.digest();
    env.restore_sim_state(&ep.initial_state)?;
    on_step(env)?;
    let g = ep.goal_dim;
    let mut first: Option<(usize, f64)> = None;
    let mut last_goal = Vec::new();
    let mut replayed_success = false;
    for t in 0..ep.steps() {
        let step = env.step(&ep.actions[t * ep.action_dim..(t + 1) * ep.action_dim])?;
        on_step(env)?;
        replayed_success = step.success;
        if first.is_none() && env.state_digest() != ep.digests[t] {
            let d = distance(
                &step.obs.achieved_goal,
                &ep.achieved_goals[t * g..(t + 1) * g],
            );
            first = Some((t + 1, d));
        }
        last_goal = step.obs.achieved_goal;
        if (step.terminated || step.truncated) && t + 1 < ep.steps() {
            break;
        }
    }
    let n = ep.steps();
    Ok(match first {
        None if reset_ok => Verdict::Identical,
        None => Verdict::ResetDiffers,
        Some((step, distance_at_step)) => Verdict::Diverged {
            step,
            distance_at_step,
            distance_at_end: if n > 0 {
                distance(&last_goal, &ep.achieved_goals[(n - 1) * g..n * g])
            } else {
                0.0
            },
            recorded_success: ep.success,
            replayed_success,
        },
    })
}

/// Loads a run's spec, checks its MJCF hashes (refusing changes unless `force`) and its saved
/// episodes, and returns the env and the episodes.
pub fn open(run: &Path, force: bool) -> Result<(Env, Vec<SavedEpisode>)> {
    let rd = RunDir::new(run);
    let spec = RunSpec::load(&rd.spec())?;
    let env = Env::new(&spec.env_config())?;
    if let Some(change) = changed_mjcf(&rd, env.info().scene)? {
        if force {
            eprintln!("warning: MJCF changed since the run: {change}; replaying anyway (--force)");
        } else {
            bail!(
                "MJCF changed since the run was recorded: {change}; replay would not be \
                 faithful (use --force to replay anyway)"
            );
        }
    }
    if !rd.episodes().exists() {
        bail!(
            "{} has no saved episodes ({} is missing)",
            run.display(),
            rd.episodes().display()
        );
    }
    let episodes = read_episodes(&rd.episodes()).map_err(anyhow::Error::msg)?;
    Ok((env, episodes))
}

/// Replays the selected episodes (all when `only` is None).
pub fn replay_run(run: &Path, only: Option<usize>, force: bool) -> Result<Vec<Replayed>> {
    let (mut env, episodes) = open(run, force)?;
    if let Some(i) = only {
        if i >= episodes.len() {
            bail!(
                "episode {i} does not exist: {} holds {} saved episodes (0..{})",
                RunDir::new(run).episodes().display(),
                episodes.len(),
                episodes.len().saturating_sub(1)
            );
        }
    }
    let mut out = Vec::new();
    for (index, ep) in episodes.into_iter().enumerate() {
        if only.is_some_and(|i| i != index) {
            continue;
        }
        let verdict = replay_episode(&mut env, &ep, |_| Ok(()))?;
        out.push(Replayed {
            index,
            episode: ep,
            verdict,
        });
    }
    Ok(out)
}

pub fn describe(r: &Replayed) -> String {
    let head = format!(
        "#{:<4} {:<36} {:>3} steps  ",
        r.index,
        r.episode.label(),
        r.episode.steps()
    );
    match &r.verdict {
        Verdict::Identical => format!("{head}identical"),
        Verdict::ResetDiffers => format!("{head}DIVERGED: the reset from seed {} gives another initial state", r.episode.seed),
        Verdict::Diverged {
            step,
            distance_at_step,
            distance_at_end,
            recorded_success,
            replayed_success,
        } => format!(
            "{head}DIVERGED at step {step}: achieved goal off by {distance_at_step:.3e} there and \
             {distance_at_end:.3e} at the end; success recorded {recorded_success}, replayed {replayed_success}"
        ),
    }
}

/// Where a rendered replay goes.
#[derive(Debug, Clone)]
pub struct RenderTarget {
    pub gif: std::path::PathBuf,
    /// Also write every frame as PNG here.
    pub frames: Option<std::path::PathBuf>,
    /// Camera name; default: [`default_camera`] (the scene's `task` camera).
    pub camera: Option<String>,
}

/// Replays one episode while rendering a frame after the reset and after every step; returns
/// the verdict and the number of frames written.
pub fn render_episode(
    env: &mut Env,
    ep: &SavedEpisode,
    target: &RenderTarget,
) -> Result<(Verdict, usize)> {
    use crate::mujoco::{render::Renderer, ObjType};
    let mut renderer = Renderer::new(env.model())?;
    let camera = match &target.camera {
        Some(c) => {
            env.model().id(ObjType::Camera, c)?;
            Some(c.clone())
        }
        None => default_camera(env.model()),
    };
    let (w, h) = renderer.size();
    if let Some(dir) = &target.frames {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let tmp = target.gif.with_extension("gif.tmp");
    let file =
        std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut gif = gif::Encoder::new(std::io::BufWriter::new(file), w as u16, h as u16, &[])?;
    gif.set_repeat(gif::Repeat::Infinite)?;
    let mut frames = 0usize;
    let verdict = replay_episode(env, ep, |env| {
        let rgb = renderer.render(env.data(), camera.as_deref())?;
        if let Some(dir) = &target.frames {
            let path = dir.join(format!("frame_{frames:04}.png"));
            let f = std::fs::File::create(&path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w as u32, h as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.write_header()?.write_image_data(&rgb)?;
        }
        let mut frame = gif::Frame::from_rgb_speed(w as u16, h as u16, &rgb, 10);
        // One env step is 0.05 s: play in real time.
        frame.delay = 5;
        gif.write_frame(&frame)?;
        frames += 1;
        Ok(())
    })?;
    drop(gif);
    std::fs::rename(&tmp, &target.gif)?;
    Ok((verdict, frames))
}
