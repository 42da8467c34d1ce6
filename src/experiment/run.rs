//! One training run: `runner train <run folder>` (the folder's files are described in
//! [`crate::store::run_folder`]). Results are appended and flushed as they happen; checkpoints are atomic and record how long each log was,
//! so a resumed run cuts the logs back and continues exactly as if it had never stopped.

use super::monitor::{Monitor, TrainScalars};
use super::spec::RunSpec;
use crate::agent::{self, Agent, BuildContext, Dims, UpdateStats};
use crate::env::mjcf::{describe_mjcf_change, mjcf_hashes};
use crate::env::Env;
use crate::rng::derive_seed;
use crate::store::checkpoint::Checkpoint;
use crate::store::csv::{fmt_num, CsvLog, EVAL_COLUMNS, TRAIN_COLUMNS};
use crate::store::episodes::{EpisodeKind, EpisodeLog};
use crate::store::fault;
use crate::store::files::{
    cut_back, present, remove_if_present, rename_into_place, write_atomic, write_temp,
};
use crate::store::lock::{LockLost, RunLock};
use crate::store::run_folder::{
    write_status, Progress, RunDir, RunState, Session, Status, Versions,
};
use crate::system::CpuMeter;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

mod episode;
use episode::run_episode;

/// Successes over this many recent training episodes are shown in progress displays.
const RECENT: usize = 20;

/// Counters that live in the checkpoint beside the learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct LoopState {
    episode: u64,
    env_steps: u64,
    gradient_steps: u64,
    wall_seconds: f64,
    recent: VecDeque<bool>,
    train_csv_len: u64,
    eval_csv_len: u64,
    episodes_len: u64,
    spec_yaml: String,
    /// An episode whose acting is done but whose end-of-episode updates a stop request cut
    /// short; its row is written once the learner has finished them.
    #[serde(default)]
    unfinished: Option<ActedEpisode>,
    /// Placement retries of every reset so far (see `Env::reset`).
    #[serde(default)]
    reset_retries: u64,
    /// Length of `tb/`'s event file (0: none, or a checkpoint from before it existed).
    #[serde(default)]
    events_len: u64,
    /// CPU seconds so far (None: a checkpoint from before it was recorded).
    #[serde(default)]
    cpu_seconds: Option<f64>,
}

/// What the row of a training episode needs from its acting phase.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ActedEpisode {
    episode: u64,
    ret: f64,
    length: usize,
    success: bool,
    exploration: f64,
    /// Updates made while acting (per-step learners): (gradient steps, loss sum, loss count).
    acting: (u64, f64, u64),
    seconds: f64,
}

#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// Draw a progress bar on a terminal.
    pub progress: bool,
    /// Stop (with a checkpoint) after this training episode.
    pub until: Option<u64>,
    /// Set by a signal handler: checkpoint at the end of the current episode and stop.
    pub stop: Option<Arc<AtomicBool>>,
    /// Start over when logs exist without a checkpoint (they are deleted).
    pub restart: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Done,
    Stopped { episode: u64 },
}

/// Finds the run folder for `path` (a folder holding `run.yaml`, or a spec file whose folder
/// is the run folder unless `out` names another), writes the resolved spec there as `run.yaml`
/// and returns the folder. A different spec already in the folder is refused.
pub fn prepare(path: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let (spec_file, dir) = if path.is_dir() {
        (path.join("run.yaml"), path.to_path_buf())
    } else {
        let parent = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        (
            path.to_path_buf(),
            out.map(Path::to_path_buf).unwrap_or(parent),
        )
    };
    let spec = RunSpec::load(&spec_file)?;
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let target = RunDir::new(&dir).spec();
    let same_file = target.canonicalize().ok() == spec_file.canonicalize().ok();
    if present(&target)? && !same_file && RunSpec::load(&target)? != spec {
        bail!(
            "{} already holds a different run spec than {}; refusing to overwrite it \
             (use another folder, or delete the old run)",
            target.display(),
            spec_file.display()
        );
    }
    let yaml = spec.to_yaml();
    let current = match std::fs::read_to_string(&target) {
        Ok(t) => Some(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", target.display())),
    };
    if current.as_deref() != Some(yaml.as_str()) {
        write_atomic(&target, yaml.as_bytes())?;
    }
    Ok(dir)
}

struct Run {
    spec: RunSpec,
    rd: RunDir,
    env: Env,
    eval_env: Env,
    agent: Box<dyn Agent>,
    state: LoopState,
    train_log: CsvLog,
    eval_log: CsvLog,
    episode_log: EpisodeLog,
    monitor: Monitor,
    lock: Option<RunLock>,
    /// `checkpoint.none` is in the folder: the first checkpoint removes it.
    first_checkpoint_pending: bool,
    cpu: CpuMeter,
}

/// Trains the run in `dir` (prepared by [`prepare`]), resuming from its checkpoint if any.
/// Holds the folder's lock while it trains: a second process gets
/// [`RunBusy`](crate::store::lock::RunBusy).
pub fn train(dir: &Path, opts: &TrainOptions) -> Result<Outcome> {
    // The run's CPU time counts its opening (envs, learner, checkpoint) too.
    let cpu = CpuMeter::start(std::process::id());
    let rd = RunDir::new(dir);
    let spec = RunSpec::load(&rd.spec())?;
    let lock = RunLock::acquire(&rd.root, &rd.lock())?;
    crate::store::run_folder::clean_up_after_kills(&rd);
    // A run that cannot open (corrupt checkpoint, changed MJCF, ...) leaves every file as it
    // was, status.json included: the error goes to stderr (train.log under a sweep).
    let mut run = open(spec, rd, opts.restart)?;
    run.lock = Some(lock);
    run.cpu = cpu;
    let result = run.train_loop(opts);
    if let Err(e) = &result {
        // A process that lost the lock leaves status.json to the new holder.
        if e.downcast_ref::<LockLost>().is_none() {
            let status = run.status(RunState::Failed, 0.0, Some(format!("{e:#}")));
            if let Err(w) = write_status(&run.rd, &status) {
                eprintln!(
                    "error: cannot record the failure in {} ({w:#}): {e:#}",
                    run.rd.status().display()
                );
            }
        }
    }
    result
}

fn open(spec: RunSpec, rd: RunDir, restart: bool) -> Result<Run> {
    let env = Env::new(&spec.env_config()).with_context(|| format!("task {}", spec.task))?;
    let eval_env = Env::new(&spec.env_config())?;
    let ctx = BuildContext {
        dims: Dims {
            obs: env.obs_dim(),
            goal: env.goal_dim(),
            action: env.action_dim(),
        },
        goal_space: env.goal_space(),
        seed: spec.seed,
        episodes: spec.episodes,
        max_steps: spec.max_steps,
    };
    let mut agent = agent::registry::build(&spec.algorithm, &spec.hyperparameters, &ctx)
        .map_err(|e| anyhow::anyhow!("{}: {}: {}", rd.spec().display(), e.key, e.message))?;
    let spec_yaml = spec.to_yaml();
    let mjcf = mjcf_hashes(env.info().scene);
    let mut versions = crate::system::versions();
    if let Some(p) = agent.layer_precision() {
        versions.cpu.push_str(&format!("; layers {p}"));
    }
    let mut sessions = read_sessions(&rd)?;

    let first_checkpoint_pending = !present(&rd.checkpoint())?;
    let state = if !first_checkpoint_pending {
        if let Some(last) = sessions.last() {
            check_same_build(last, &mjcf, &versions, &spec, &rd)?;
        }
        resume_state(&rd, spec_yaml, agent.as_mut())?
    } else {
        fresh_state(&rd, restart, spec_yaml)?
    };
    let train_log = CsvLog::open(&rd.train_csv(), TRAIN_COLUMNS)?;
    let eval_log = CsvLog::open(&rd.eval_csv(), EVAL_COLUMNS)?;
    let episode_log = EpisodeLog::open(&rd.episodes())?;
    let monitor = Monitor::open(&rd, &spec)?;

    sessions.push(Session {
        from_episode: state.episode,
        versions,
        mjcf,
    });
    write_atomic(&rd.versions(), &serde_json::to_vec_pretty(&sessions)?)?;

    Ok(Run {
        spec,
        rd,
        env,
        eval_env,
        agent,
        state,
        train_log,
        eval_log,
        episode_log,
        monitor,
        lock: None,
        first_checkpoint_pending,
        cpu: CpuMeter::start(std::process::id()),
    })
}

/// The sessions versions.json records (none yet: empty).
fn read_sessions(rd: &RunDir) -> Result<Vec<Session>> {
    Ok(match std::fs::read(rd.versions()) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .with_context(|| format!("{} is corrupt", rd.versions().display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => {
            return Err(e).with_context(|| format!("cannot read {}", rd.versions().display()))
        }
    })
}

/// Refuses to resume on other MJCF files than the run last trained on; warns of another build.
fn check_same_build(
    last: &Session,
    mjcf: &[(String, String)],
    versions: &Versions,
    spec: &RunSpec,
    rd: &RunDir,
) -> Result<()> {
    if last.mjcf != mjcf {
        bail!(
            "the MJCF files of task {} changed since this run last trained ({}): resuming \
             would mix two models in one run; restore them (see versions.json) or start a \
             new run",
            spec.task,
            describe_mjcf_change(&last.mjcf, mjcf)
        );
    }
    if &last.versions != versions {
        eprintln!(
            "warning: resuming {} with other versions than its last session's ({}): the \
             rest of the run follows the new ones, so its bytes are not those of a run that \
             never stopped; versions.json records both",
            rd.root.display(),
            versions.changes_from(&last.versions)
        );
    }
    Ok(())
}

/// The loop state and learner of the checkpoint; the logs cut back to it.
fn resume_state(rd: &RunDir, spec_yaml: String, agent: &mut dyn Agent) -> Result<LoopState> {
    // Refuse a bad checkpoint before touching anything else in the folder.
    let ck = Checkpoint::read(&rd.checkpoint())?;
    let state: LoopState = ck.get_json("run")?;
    if state.spec_yaml != spec_yaml {
        bail!(
            "{} was written for a different run spec than {}: refusing to resume",
            rd.checkpoint().display(),
            rd.spec().display()
        );
    }
    agent.load(&ck).with_context(|| {
        format!(
            "cannot restore the learner from {}",
            rd.checkpoint().display()
        )
    })?;
    cut_back(&rd.train_csv(), state.train_csv_len)?;
    cut_back(&rd.eval_csv(), state.eval_csv_len)?;
    if state.episodes_len > 0 || present(&rd.episodes())? {
        cut_back(&rd.episodes(), state.episodes_len)?;
    }
    if present(&rd.events())? {
        cut_back(&rd.events(), state.events_len)?;
    }
    // Left by a process killed between its first checkpoint's rename and the removal.
    remove_if_present(&rd.no_checkpoint_yet())?;
    Ok(state)
}

/// A run starting at episode 0: logs left by an earlier start are refused (unless `restart`)
/// or removed.
fn fresh_state(rd: &RunDir, restart: bool, spec_yaml: String) -> Result<LoopState> {
    let logs = [rd.train_csv(), rd.eval_csv(), rd.episodes()];
    clear_for_fresh_start(rd, &logs, restart, " (its seed writes the same rows again)")?;
    Ok(LoopState {
        episode: 0,
        env_steps: 0,
        gradient_steps: 0,
        wall_seconds: 0.0,
        cpu_seconds: Some(0.0),
        recent: VecDeque::new(),
        train_csv_len: 0,
        eval_csv_len: 0,
        episodes_len: 0,
        spec_yaml,
        unfinished: None,
        reset_retries: 0,
        events_len: 0,
    })
}

pub(super) fn collapse_note(spec: &RunSpec, w: super::collapse::Warning) -> String {
    format!(
        "warning: {} {} seed {}: {}",
        spec.task,
        spec.variant,
        spec.seed,
        super::collapse::describe(&w)
    )
}

/// Prepares `rd` for a start at episode 0 (ours and SB3's runs): `logs` left by an earlier start
/// are refused unless `restart`, or the run never checkpointed (then they are regenerated);
/// `checkpoint.none` marks the folder until the first checkpoint; the logs and the TensorBoard
/// file are removed. `redo` ends the sentences that say what a start over does.
pub(super) fn clear_for_fresh_start(
    rd: &RunDir,
    logs: &[PathBuf],
    restart: bool,
    redo: &str,
) -> Result<()> {
    let never_checkpointed = present(&rd.no_checkpoint_yet())?;
    let mut found = Vec::new();
    for p in logs {
        if present(p)? {
            found.push(
                p.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned(),
            );
        }
    }
    if !found.is_empty() && !restart && !never_checkpointed {
        bail!(
            "{} has no checkpoint.bin but holds {}: refusing to start over and lose them; \
             restore the checkpoint, or pass --restart to delete them and start at episode 0",
            rd.root.display(),
            found.join(", ")
        );
    }
    if !found.is_empty() && never_checkpointed {
        eprintln!(
            "note: {} stopped before its first checkpoint: starting over at episode 0{redo}",
            rd.root.display()
        );
    }
    // Before any log row: from here until the first checkpoint, logs may be regenerated.
    if !never_checkpointed {
        let text = format!(
            "This run has not written its first checkpoint yet. If it stops before then, it \
             starts over at episode 0{redo}.\n"
        );
        write_atomic(&rd.no_checkpoint_yet(), text.as_bytes())
            .with_context(|| format!("cannot write {}", rd.no_checkpoint_yet().display()))?;
    }
    for p in logs.iter().chain([&rd.events()]) {
        remove_if_present(p)?;
    }
    Ok(())
}

impl Run {
    fn status(&self, state: RunState, steps_per_second: f64, reason: Option<String>) -> Status {
        let s = &self.state;
        let progress = Progress {
            episode: s.episode,
            episodes: self.spec.episodes,
            env_steps: s.env_steps,
            wall_seconds: s.wall_seconds,
            recent: &s.recent,
        };
        Status {
            cpu_seconds: s.cpu_seconds,
            reset_retries: s.reset_retries,
            loss_ratio: self.monitor.watch.ratio,
            collapse_warning: self.monitor.watch.warning,
            ..Status::of(state, progress, steps_per_second, reason)
        }
    }

    /// Fails unless this process still holds the run folder's lock.
    fn guard(&self) -> Result<()> {
        self.lock.as_ref().map_or(Ok(()), |l| l.check())
    }

    fn checkpoint(&mut self) -> Result<()> {
        self.guard()?;
        self.cpu.charge(&mut self.state.cpu_seconds);
        self.train_log.check_untouched()?;
        self.eval_log.check_untouched()?;
        self.episode_log.check_untouched()?;
        self.train_log.sync()?;
        self.eval_log.sync()?;
        self.episode_log.sync()?;
        self.state.train_csv_len = self.train_log.len()?;
        self.state.eval_csv_len = self.eval_log.len()?;
        self.state.episodes_len = self.episode_log.len()?;
        self.state.events_len = self.monitor.len()?;
        let mut ck = Checkpoint::new();
        ck.put_json("run", &self.state);
        self.agent.save(&mut ck);
        let path = self.rd.checkpoint();
        let cannot = || format!("cannot write {}", path.display());
        let tmp = write_temp(&path, &ck.to_bytes()).with_context(cannot)?;
        // Saving can take long enough for the lock to be broken meanwhile: look again before
        // the new holder's checkpoint could be replaced.
        if let Err(e) = self.guard() {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        fault::point("checkpoint_written");
        rename_into_place(&tmp, &path).with_context(cannot)?;
        fault::point("checkpoint_renamed");
        if self.first_checkpoint_pending {
            remove_if_present(&self.rd.no_checkpoint_yet())?;
            self.first_checkpoint_pending = false;
        }
        Ok(())
    }

    /// Writes status.json unless this process has lost the lock.
    fn record_status(&self, status: &Status) -> Result<()> {
        self.guard()?;
        write_status(&self.rd, status)
    }

    fn evaluate(&mut self) -> Result<()> {
        let k = self.spec.eval.episodes;
        let round = self.state.episode / self.spec.eval.every;
        let (mut successes, mut ret, mut len) = (0u64, 0.0, 0u64);
        for i in 0..k {
            let seed = derive_seed(self.spec.seed, "eval-env", round * k + i);
            let record =
                self.spec
                    .save_episodes
                    .eval
                    .then_some((EpisodeKind::Eval, self.state.episode, i));
            let r = run_episode(&mut self.eval_env, self.agent.as_mut(), seed, false, record)?;
            fault::point("eval_episode");
            self.state.reset_retries += u64::from(self.eval_env.last_reset_retries());
            successes += r.success as u64;
            ret += r.ret;
            len += r.length as u64;
            if let Some(s) = r.saved {
                self.guard()?;
                self.episode_log.append(&s)?;
            }
        }
        let n = k.max(1) as f64;
        self.guard()?;
        self.eval_log.append(&[
            self.state.episode.to_string(),
            self.state.env_steps.to_string(),
            fmt_num(successes as f64 / n),
            fmt_num(ret / n),
            fmt_num(len as f64 / n),
            fmt_num(self.state.wall_seconds),
        ])?;
        let episode = self.state.episode;
        (self.monitor).eval(episode, successes as f64 / n, ret / n, len as f64 / n)
    }

    /// Writes the row of an episode whose updates are done, evaluates and checkpoints on
    /// schedule, and updates the status.
    fn finish_episode(
        &mut self,
        acted: ActedEpisode,
        updates: UpdateStats,
        extra_seconds: f64,
        bar: &ProgressBar,
    ) -> Result<()> {
        self.guard()?;
        let episode = acted.episode;
        let mut stats = UpdateStats {
            gradient_steps: acted.acting.0,
            loss_sum: acted.acting.1,
            loss_count: acted.acting.2,
        };
        stats.add(updates);
        if stats.loss_count > 0 && !stats.mean_loss().is_finite() {
            bail!(
                "training diverged: mean loss is {} in episode {episode}",
                stats.mean_loss()
            );
        }
        let seconds = acted.seconds + extra_seconds;
        let st = &mut self.state;
        st.episode = episode;
        st.env_steps += acted.length as u64;
        st.gradient_steps += stats.gradient_steps;
        st.recent.push_back(acted.success);
        if st.recent.len() > RECENT {
            st.recent.pop_front();
        }
        st.wall_seconds += seconds;
        self.cpu.charge(&mut st.cpu_seconds);
        self.train_log.append(&[
            episode.to_string(),
            st.env_steps.to_string(),
            (acted.success as u8).to_string(),
            fmt_num(acted.ret),
            acted.length.to_string(),
            fmt_num(acted.exploration),
            fmt_num(stats.mean_loss()),
            st.gradient_steps.to_string(),
            fmt_num(st.wall_seconds),
        ])?;
        let sps = acted.length as f64 / seconds.max(1e-9);
        let raised = self.monitor.train(&TrainScalars {
            episode,
            success: acted.success,
            ret: acted.ret,
            length: acted.length,
            exploration: acted.exploration,
            mean_loss: stats.mean_loss(),
            steps_per_second: sps,
            diagnostics: self.agent.take_diagnostics(),
        })?;
        if let Some(w) = raised {
            bar.println(collapse_note(&self.spec, w));
        }
        if episode.is_multiple_of(self.spec.eval.every) {
            let t = Instant::now();
            self.evaluate()?;
            self.state.wall_seconds += t.elapsed().as_secs_f64();
            self.cpu.charge(&mut self.state.cpu_seconds);
        }
        if episode.is_multiple_of(self.spec.checkpoint_every) || episode == self.spec.episodes {
            self.checkpoint()?;
        }
        let status = self.status(RunState::Running, sps, None);
        bar.set_position(episode);
        let warned = if status.collapse_warning.is_some() {
            "  COLLAPSE WARNING"
        } else {
            ""
        };
        bar.set_message(format!(
            "success {:.0}%  {:.0} steps/s{warned}",
            100.0 * status.recent_success,
            sps
        ));
        self.record_status(&status)
    }

    fn train_loop(&mut self, opts: &TrainOptions) -> Result<Outcome> {
        let total = self.spec.episodes;
        let bar = if opts.progress {
            ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30.cyan/blue}] {pos}/{len} episodes  {msg}  ETA {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(format!(
            "{} {} seed {}",
            self.spec.task, self.spec.variant, self.spec.seed
        ));
        bar.set_position(self.state.episode);
        self.record_status(&self.status(RunState::Running, 0.0, None))?;

        let stop_requested = || opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
        if let Some(stop) = &opts.stop {
            self.agent.watch_stop(Arc::clone(stop));
        }
        let stopped = |run: &mut Run| -> Result<Outcome> {
            run.checkpoint()?;
            run.cpu.charge(&mut run.state.cpu_seconds);
            run.record_status(&run.status(RunState::Stopped, 0.0, None))?;
            bar.abandon_with_message("stopped (checkpointed)");
            Ok(Outcome::Stopped {
                episode: run.state.episode,
            })
        };
        if let Some(acted) = self.state.unfinished.take() {
            // Resume the end-of-episode updates a stop request interrupted.
            let started = Instant::now();
            let stats = self.agent.finish_end_episode()?;
            if self.agent.end_episode_pending() {
                self.state.unfinished = Some(acted);
                return stopped(self);
            }
            self.finish_episode(acted, stats, started.elapsed().as_secs_f64(), &bar)?;
        }
        while self.state.episode < total {
            if stop_requested() || opts.until.is_some_and(|u| self.state.episode >= u) {
                return stopped(self);
            }
            let started = Instant::now();
            let episode = self.state.episode + 1;
            let seed = derive_seed(self.spec.seed, "train-env", episode);
            let every = self.spec.save_episodes.train_every;
            let record = (every > 0 && episode.is_multiple_of(every)).then_some((
                EpisodeKind::Train,
                episode,
                0,
            ));
            let exploration = self.agent.exploration();
            let r = run_episode(&mut self.env, self.agent.as_mut(), seed, true, record)?;
            self.guard()?;
            self.state.reset_retries += u64::from(self.env.last_reset_retries());
            if let Some(s) = &r.saved {
                self.episode_log.append(s)?;
            }
            let stats = self.agent.end_episode(episode)?;
            let acted = ActedEpisode {
                episode,
                ret: r.ret,
                length: r.length,
                success: r.success,
                exploration,
                acting: (r.stats.gradient_steps, r.stats.loss_sum, r.stats.loss_count),
                seconds: started.elapsed().as_secs_f64(),
            };
            if self.agent.end_episode_pending() {
                self.state.unfinished = Some(acted);
                return stopped(self);
            }
            self.finish_episode(acted, stats, 0.0, &bar)?;
        }
        self.cpu.charge(&mut self.state.cpu_seconds);
        self.record_status(&self.status(RunState::Done, 0.0, None))?;
        bar.finish_with_message("done");
        Ok(Outcome::Done)
    }
}

/// Installs SIGINT/SIGTERM/SIGUSR1 handlers that set the returned flag. A second Ctrl-C
/// (SIGINT while the flag is set) exits at once; SIGTERM and SIGUSR1, which schedulers send,
/// only ever ask for a checkpoint.
pub fn install_stop_handlers() -> Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
    let flag = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register_conditional_shutdown(SIGINT, 130, Arc::clone(&flag))?;
    for sig in [SIGINT, SIGTERM, SIGUSR1] {
        signal_hook::flag::register(sig, Arc::clone(&flag))?;
    }
    Ok(flag)
}
