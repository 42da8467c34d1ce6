//! The run loop of an SB3 run: this process writes the folder, the Python child learns.

use super::{keys, python, require_python, INSTALL, PROTOCOL};
use crate::env::mjcf::{describe_mjcf_change, mjcf_hashes};
use crate::experiment::monitor::{Monitor, TrainScalars};
use crate::experiment::run::{clear_for_fresh_start, collapse_note, Outcome, TrainOptions};
use crate::experiment::spec::RunSpec;
use crate::store::checkpoint::Checkpoint;
use crate::store::csv::{fmt_num, CsvLog, EVAL_COLUMNS, TRAIN_COLUMNS};
use crate::store::fault;
use crate::store::files::{
    cut_back, present, remove_if_present, rename_into_place, write_atomic, write_temp,
};
use crate::store::lock::{LockLost, RunLock};
use crate::store::run_folder::{write_status, Progress, RunDir, RunState, Session, Status};
use crate::system::CpuMeter;
use anyhow::{anyhow, bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::Duration;

/// Successes over this many recent training episodes go into status.json (as ours).
const RECENT: usize = 20;

/// Checkpoint section with this process's counters; the Python state is in [`PY_SECTION`].
const RUN_SECTION: &str = "sb3_run";
const PY_SECTION: &str = "sb3_python";

/// What a temporary file of the Python side's state is called.
const STATE_TMP: &str = "checkpoint.sb3.tmp";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct LoopState {
    episode: u64,
    env_steps: u64,
    gradient_steps: u64,
    wall_seconds: f64,
    recent: VecDeque<bool>,
    train_csv_len: u64,
    eval_csv_len: u64,
    spec_yaml: String,
    /// tb/'s event file length (0 when off; absent from checkpoints written before SB3 runs
    /// had TensorBoard files).
    #[serde(default)]
    events_len: u64,
    /// The trainer processes' CPU seconds so far (None: a checkpoint from before it was
    /// recorded).
    #[serde(default)]
    cpu_seconds: Option<f64>,
}

/// One line from the Python side.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Message {
    Ready {
        versions: BTreeMap<String, String>,
    },
    Train {
        episode: u64,
        success: bool,
        #[serde(rename = "return")]
        ret: f64,
        length: u64,
        exploration: f64,
        mean_loss: Option<f64>,
        gradient_steps: u64,
        seconds: f64,
    },
    Eval {
        episode: u64,
        success_rate: f64,
        mean_return: f64,
        mean_length: f64,
        seconds: f64,
    },
    /// Its state is in the temporary file; it waits for "ok".
    Checkpoint {
        episode: u64,
    },
    End {
        state: String,
    },
    Error {
        message: String,
    },
}

/// The first line the Python side reads.
#[derive(Serialize)]
struct Start<'a> {
    protocol: u64,
    spec: &'a RunSpec,
    /// A file holding the state to resume from (none: a fresh start).
    resume: Option<PathBuf>,
    /// Where to write the state at each checkpoint.
    state_out: PathBuf,
    until: Option<u64>,
    episode: u64,
    gradient_steps: u64,
}

struct Run {
    spec: RunSpec,
    rd: RunDir,
    state: LoopState,
    train_log: CsvLog,
    eval_log: CsvLog,
    monitor: Monitor,
    lock: RunLock,
    first_checkpoint_pending: bool,
}

/// Trains the SB3 run in `dir` (prepared by `run::prepare`), resuming from its checkpoint.
pub fn train(dir: &Path, opts: &TrainOptions) -> Result<Outcome> {
    let rd = RunDir::new(dir);
    let spec = RunSpec::load(&rd.spec())?;
    // The full check (`preflight`) costs a Python start; the sweep did it. Here the trainer's
    // `ready` line tells its versions, and a trainer that cannot start names the fix.
    require_python()?;
    let lock = RunLock::acquire(&rd.root, &rd.lock())?;
    crate::store::run_folder::clean_up_after_kills(&rd);
    let (mut run, resume) = open(spec, rd, lock, opts.restart)?;
    let result = run.supervise(resume.as_deref(), opts);
    if let Some(p) = resume {
        let _ = std::fs::remove_file(p);
    }
    let _ = std::fs::remove_file(run.rd.root.join(STATE_TMP));
    if let Err(e) = &result {
        if e.downcast_ref::<LockLost>().is_none() {
            let status = run.status(RunState::Failed, 0.0, Some(format!("{e:#}")));
            if let Err(w) = write_status(&run.rd, &status) {
                eprintln!("error: cannot record the failure ({w:#}): {e:#}");
            }
        }
    }
    result
}

/// Opens the folder as `run::open` does; returns the run and, when resuming, a file with the
/// Python side's state.
fn open(spec: RunSpec, rd: RunDir, lock: RunLock, restart: bool) -> Result<(Run, Option<PathBuf>)> {
    let spec_yaml = spec.to_yaml();
    let scene = crate::env::tasks::info(&spec.task)?.scene;
    let mjcf = mjcf_hashes(scene);
    let first_checkpoint_pending = !present(&rd.checkpoint())?;
    let mut resume = None;
    let state = if !first_checkpoint_pending {
        if let Some(last) = read_sessions(&rd)?.last() {
            if last.mjcf != mjcf {
                bail!(
                    "the MJCF files of task {} changed since this run last trained ({}): \
                     restore them (see versions.json) or start a new run",
                    spec.task,
                    describe_mjcf_change(&last.mjcf, &mjcf)
                );
            }
        }
        let ck = Checkpoint::read(&rd.checkpoint())?;
        let state: LoopState = ck.get_json(RUN_SECTION)?;
        if state.spec_yaml != spec_yaml {
            bail!(
                "{} was written for a different run spec than {}: refusing to resume",
                rd.checkpoint().display(),
                rd.spec().display()
            );
        }
        let p = rd.root.join("checkpoint.sb3.resume.tmp");
        write_atomic(&p, ck.get(PY_SECTION)?)
            .with_context(|| format!("cannot write {}", p.display()))?;
        resume = Some(p);
        cut_back(&rd.train_csv(), state.train_csv_len)?;
        cut_back(&rd.eval_csv(), state.eval_csv_len)?;
        if present(&rd.events())? {
            cut_back(&rd.events(), state.events_len)?;
        }
        remove_if_present(&rd.no_checkpoint_yet())?;
        state
    } else {
        clear_for_fresh_start(&rd, &[rd.train_csv(), rd.eval_csv()], restart, "")?;
        LoopState {
            episode: 0,
            env_steps: 0,
            gradient_steps: 0,
            wall_seconds: 0.0,
            cpu_seconds: Some(0.0),
            recent: VecDeque::new(),
            train_csv_len: 0,
            eval_csv_len: 0,
            spec_yaml,
            events_len: 0,
        }
    };
    let train_log = CsvLog::open(&rd.train_csv(), TRAIN_COLUMNS)?;
    let eval_log = CsvLog::open(&rd.eval_csv(), EVAL_COLUMNS)?;
    let monitor = Monitor::open(&rd, &spec)?;
    let run = Run {
        spec,
        rd,
        state,
        train_log,
        eval_log,
        monitor,
        lock,
        first_checkpoint_pending,
    };
    Ok((run, resume))
}

fn read_sessions(rd: &RunDir) -> Result<Vec<Session>> {
    match std::fs::read(rd.versions()) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .with_context(|| format!("{} is corrupt", rd.versions().display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", rd.versions().display())),
    }
}

/// Passes a stop request on to the Python side (SIGTERM): it checkpoints and ends the run.
fn forward_stop(child: &Child_) {
    use nix::sys::signal::{kill, Signal};
    use nix::unistd::Pid;
    let _ = kill(Pid::from_raw(child.child.id() as i32), Signal::SIGTERM);
}

/// The trainer's output ended before the run did: it could not start, or it died.
fn ended_early(child: &mut Child_, py: &Path, ready: bool) -> anyhow::Error {
    let status = match child.child.wait() {
        Ok(status) => status,
        Err(e) => return e.into(),
    };
    if !ready {
        return anyhow!(
            "{} could not start the SB3 trainer ({status}; its error is above, \
             or in train.log): make its environment with `{INSTALL}`",
            py.display()
        );
    }
    anyhow!(
        "the SB3 trainer ({} pid {}) ended before the run did ({status}); \
         its last checkpoint stands: run again to resume",
        py.display(),
        child.child.id()
    )
}

/// The Python side's stable-baselines3 is the one this runner's keys are for.
fn check_version(versions: &BTreeMap<String, String>, py: &Path) -> Result<()> {
    let have = versions
        .get("stable_baselines3")
        .map_or("none", String::as_str);
    if have != keys::SB3_VERSION {
        bail!(
            "{} has stable-baselines3 {have}, this runner's keys are {}'s: \
             reinstall it with `{INSTALL}`",
            py.display(),
            keys::SB3_VERSION
        );
    }
    Ok(())
}

/// The child and the lines it writes (read on a thread so that stop requests are seen).
struct Child_ {
    child: Child,
    /// Its CPU time, from its start.
    cpu: CpuMeter,
    stdin: ChildStdin,
    lines: mpsc::Receiver<std::io::Result<String>>,
}

fn spawn(py: &Path) -> Result<Child_> {
    let mut child = Command::new(py)
        .args(["-m", "panda_rl.sb3_train"])
        .env("PYTHONUNBUFFERED", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start {}", py.display()))?;
    let stdin = child.stdin.take().expect("piped");
    let stdout = child.stdout.take().expect("piped");
    let (tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    Ok(Child_ {
        cpu: CpuMeter::from_process_start(child.id()),
        child,
        stdin,
        lines,
    })
}

impl Drop for Child_ {
    fn drop(&mut self) {
        // Gone already unless this process stops on an error.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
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
            loss_ratio: self.monitor.watch.ratio,
            collapse_warning: self.monitor.watch.warning,
            ..Status::of(state, progress, steps_per_second, reason)
        }
    }

    fn record_status(&self, status: &Status) -> Result<()> {
        self.lock.check()?;
        write_status(&self.rd, status)
    }

    fn checkpoint(&mut self) -> Result<()> {
        self.lock.check()?;
        let state_file = self.rd.root.join(STATE_TMP);
        let python_state = std::fs::read(&state_file).with_context(|| {
            format!("the SB3 trainer left no state in {}", state_file.display())
        })?;
        self.train_log.check_untouched()?;
        self.eval_log.check_untouched()?;
        self.train_log.sync()?;
        self.eval_log.sync()?;
        self.state.train_csv_len = self.train_log.len()?;
        self.state.eval_csv_len = self.eval_log.len()?;
        self.state.events_len = self.monitor.len()?;
        let mut ck = Checkpoint::new();
        ck.put_json(RUN_SECTION, &self.state);
        ck.put(PY_SECTION, python_state);
        let path = self.rd.checkpoint();
        let cannot = || format!("cannot write {}", path.display());
        let tmp = write_temp(&path, &ck.to_bytes()).with_context(cannot)?;
        if let Err(e) = self.lock.check() {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        fault::point("checkpoint_written");
        rename_into_place(&tmp, &path).with_context(cannot)?;
        fault::point("checkpoint_renamed");
        remove_if_present(&state_file)?;
        if self.first_checkpoint_pending {
            remove_if_present(&self.rd.no_checkpoint_yet())?;
            self.first_checkpoint_pending = false;
        }
        Ok(())
    }

    fn supervise(&mut self, resume: Option<&Path>, opts: &TrainOptions) -> Result<Outcome> {
        let py = python();
        let mut child = spawn(&py)?;
        self.hand_over(&mut child, resume, opts)?;
        self.record_status(&self.status(RunState::Running, 0.0, None))?;
        let stop_requested = || opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
        let mut forwarded = false;
        let mut ready = false;
        loop {
            let text = match child.lines.recv_timeout(Duration::from_millis(100)) {
                Ok(line) => line.context("cannot read the SB3 trainer's output")?,
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if stop_requested() && !forwarded {
                        forwarded = true;
                        forward_stop(&child);
                    }
                    continue;
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(ended_early(&mut child, &py, ready));
                }
            };
            let msg: Message = serde_json::from_str(&text).map_err(|e| {
                anyhow!("the SB3 trainer wrote a line this runner cannot read ({e}): {text}")
            })?;
            match msg {
                Message::Ready { versions } => {
                    check_version(&versions, &py)?;
                    ready = true;
                    self.record_session(versions)?;
                }
                train @ Message::Train { .. } => {
                    child.cpu.charge(&mut self.state.cpu_seconds);
                    self.on_train(train)?
                }
                eval @ Message::Eval { .. } => {
                    child.cpu.charge(&mut self.state.cpu_seconds);
                    self.on_eval(eval)?
                }
                Message::Checkpoint { episode } => self.on_checkpoint(episode, &mut child)?,
                Message::End { state } => return self.on_end(&state, &mut child),
                Message::Error { message } => bail!("{message}"),
            }
        }
    }

    /// The start line: the run, where to resume from, and how far to go.
    fn hand_over(
        &self,
        child: &mut Child_,
        resume: Option<&Path>,
        opts: &TrainOptions,
    ) -> Result<()> {
        let start = Start {
            protocol: PROTOCOL,
            spec: &self.spec,
            resume: resume.map(Path::to_path_buf),
            state_out: self.rd.root.join(STATE_TMP),
            until: opts.until,
            episode: self.state.episode,
            gradient_steps: self.state.gradient_steps,
        };
        let mut line = serde_json::to_string(&start)?;
        line.push('\n');
        child
            .stdin
            .write_all(line.as_bytes())
            .and_then(|()| child.stdin.flush())
            .context("cannot hand the run to the SB3 trainer")
    }

    /// A training episode: its train.csv row and the status.
    fn on_train(&mut self, train: Message) -> Result<()> {
        let Message::Train {
            episode,
            success,
            ret,
            length,
            exploration,
            mean_loss,
            gradient_steps,
            seconds,
        } = train
        else {
            unreachable!("on_train takes Message::Train")
        };
        self.lock.check()?;
        if episode != self.state.episode + 1 {
            bail!(
                "the SB3 trainer reported episode {episode} after episode {}",
                self.state.episode
            );
        }
        let st = &mut self.state;
        st.episode = episode;
        st.env_steps += length;
        st.gradient_steps = gradient_steps;
        st.wall_seconds += seconds;
        st.recent.push_back(success);
        if st.recent.len() > RECENT {
            st.recent.pop_front();
        }
        let loss = mean_loss.unwrap_or(f64::NAN);
        if !loss.is_nan() && !loss.is_finite() {
            bail!("training diverged: mean loss is {loss} in episode {episode}");
        }
        self.train_log.append(&[
            episode.to_string(),
            st.env_steps.to_string(),
            (success as u8).to_string(),
            fmt_num(ret),
            length.to_string(),
            fmt_num(exploration),
            fmt_num(loss),
            st.gradient_steps.to_string(),
            fmt_num(st.wall_seconds),
        ])?;
        let sps = length as f64 / seconds.max(1e-9);
        let raised = self.monitor.train(&TrainScalars {
            episode,
            success,
            ret,
            length: length as usize,
            exploration,
            mean_loss: loss,
            steps_per_second: sps,
            diagnostics: Vec::new(),
        })?;
        if let Some(w) = raised {
            eprintln!("{}", collapse_note(&self.spec, w));
        }
        self.record_status(&self.status(RunState::Running, sps, None))?;
        Ok(())
    }

    /// An evaluation on the schedule: its eval.csv row.
    fn on_eval(&mut self, eval: Message) -> Result<()> {
        let Message::Eval {
            episode,
            success_rate,
            mean_return,
            mean_length,
            seconds,
        } = eval
        else {
            unreachable!("on_eval takes Message::Eval")
        };
        self.lock.check()?;
        if episode != self.state.episode || episode % self.spec.eval.every != 0 {
            bail!(
                "the SB3 trainer evaluated after episode {episode}, off the schedule \
                 (every {} episodes; at episode {})",
                self.spec.eval.every,
                self.state.episode
            );
        }
        self.eval_log.append(&[
            episode.to_string(),
            self.state.env_steps.to_string(),
            fmt_num(success_rate),
            fmt_num(mean_return),
            fmt_num(mean_length),
            fmt_num(self.state.wall_seconds),
        ])?;
        self.monitor
            .eval(episode, success_rate, mean_return, mean_length)?;
        self.state.wall_seconds += seconds;
        Ok(())
    }

    /// The Python side saved its state: the checkpoint is written, then it is told so.
    fn on_checkpoint(&mut self, episode: u64, child: &mut Child_) -> Result<()> {
        if episode != self.state.episode {
            bail!(
                "the SB3 trainer checkpointed episode {episode} at episode {}",
                self.state.episode
            );
        }
        child.cpu.charge(&mut self.state.cpu_seconds);
        self.checkpoint()?;
        child
            .stdin
            .write_all(b"ok\n")
            .and_then(|()| child.stdin.flush())
            .context("cannot tell the SB3 trainer its checkpoint is written")?;
        Ok(())
    }

    /// The Python side ended the run (done or stopped): the final status.
    fn on_end(&mut self, state: &str, child: &mut Child_) -> Result<Outcome> {
        // Before the wait: a reaped child has no /proc entry.
        child.cpu.charge(&mut self.state.cpu_seconds);
        let exit = child.child.wait()?;
        if !exit.success() {
            bail!("the SB3 trainer exited with {exit} after it ended the run");
        }
        match state {
            "done" if self.state.episode == self.spec.episodes => {
                self.record_status(&self.status(RunState::Done, 0.0, None))?;
                Ok(Outcome::Done)
            }
            "stopped" => {
                self.record_status(&self.status(RunState::Stopped, 0.0, None))?;
                Ok(Outcome::Stopped {
                    episode: self.state.episode,
                })
            }
            other => bail!(
                "the SB3 trainer ended ({other}) at episode {} of {}",
                self.state.episode,
                self.spec.episodes
            ),
        }
    }

    /// Appends this session to versions.json: ours, with the Python side's versions.
    fn record_session(&self, reported: BTreeMap<String, String>) -> Result<()> {
        let mut sessions = read_sessions(&self.rd)?;
        let mut versions = crate::system::versions();
        versions.python = Some(reported);
        let scene = crate::env::tasks::info(&self.spec.task)?.scene;
        sessions.push(Session {
            from_episode: self.state.episode,
            versions,
            mjcf: mjcf_hashes(scene),
        });
        self.lock.check()?;
        write_atomic(&self.rd.versions(), &serde_json::to_vec_pretty(&sessions)?)?;
        Ok(())
    }
}
