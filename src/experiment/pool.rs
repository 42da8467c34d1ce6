//! The local backend: runs of a sweep as child processes, `jobs` at a time.

use super::sweep::{GridRun, Sweep};
use crate::store::run_folder::{RunDir, RunState, Status};
use anyhow::{Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::fs::OpenOptions;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, PartialEq)]
pub enum RunOutcome {
    /// Already finished before this sweep started.
    Skipped,
    Done,
    /// Stopped with a checkpoint (Ctrl-C, a signal).
    Stopped,
    Failed {
        reason: String,
        log: PathBuf,
    },
    /// Never started because the sweep was stopped.
    NotStarted,
    /// Did not exit within the grace period after SIGTERM and was killed (SIGKILL); its last
    /// checkpoint stands.
    Killed {
        grace: Duration,
    },
    /// Another process holds the run folder's lock (who, from the child's last error line).
    Busy {
        holder: String,
    },
}

#[derive(Debug, Clone)]
pub struct RunReport {
    pub index: usize,
    pub dir: PathBuf,
    pub task: String,
    pub variant: String,
    pub seed: u64,
    pub outcome: RunOutcome,
}

pub struct PoolOptions {
    pub jobs: usize,
    pub progress: bool,
    pub stop: Arc<AtomicBool>,
    /// The `runner` binary to start children with.
    pub runner: PathBuf,
    /// How long a child asked to stop (SIGTERM) may take to checkpoint and exit before it is
    /// killed (SIGKILL to its process group).
    pub grace: Duration,
    /// Set on SIGHUP (the terminal is gone): the sweep carries on without its display and
    /// logs to `log`.
    pub hangup: Arc<AtomicBool>,
    /// The sweep's log once it runs without a terminal (`<out>/sweep.log`).
    pub log: PathBuf,
    /// No terminal from the start (`--detach`): stderr already is the log.
    pub unattended: bool,
}

/// How often a sweep without a terminal logs its runs' progress.
pub const LOG_EVERY: Duration = Duration::from_secs(60);

/// Points stdout and stderr at `log` (appending), so that nothing written after the terminal
/// hung up fails and everything lands in the sweep's log.
pub fn redirect_output(log: &std::path::Path) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    let f = OpenOptions::new().create(true).append(true).open(log)?;
    for fd in [1, 2] {
        nix::unistd::dup2(f.as_raw_fd(), fd)?;
    }
    Ok(())
}

/// Default of [`PoolOptions::grace`]; `PANDA_RL_STOP_GRACE_SECONDS` overrides it.
pub const DEFAULT_STOP_GRACE: Duration = Duration::from_secs(120);

/// The grace period from `PANDA_RL_STOP_GRACE_SECONDS`, else [`DEFAULT_STOP_GRACE`].
pub fn stop_grace_from_env() -> Duration {
    std::env::var("PANDA_RL_STOP_GRACE_SECONDS")
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .map_or(DEFAULT_STOP_GRACE, Duration::from_secs_f64)
}

struct Active {
    run: GridRun,
    child: Child,
    bar: ProgressBar,
    /// When SIGTERM was sent, and whether SIGKILL followed.
    signalled: Option<Instant>,
    killed: bool,
}

fn report(run: &GridRun, outcome: RunOutcome) -> RunReport {
    RunReport {
        index: run.index,
        dir: run.dir.clone(),
        task: run.spec.task.clone(),
        variant: run.spec.variant.clone(),
        seed: run.spec.seed,
        outcome,
    }
}

/// How many runs have a report: they ended in this sweep or were finished before it.
fn ended(reports: &[Option<RunReport>]) -> usize {
    reports.iter().flatten().count()
}

fn spawn(opts: &PoolOptions, run: &GridRun) -> Result<Child> {
    let log_path = RunDir::new(&run.dir).log();
    let log = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("cannot open {}", log_path.display()))?;
    use std::os::unix::process::CommandExt;
    Command::new(&opts.runner)
        // Its own process group: a Ctrl-C in the terminal reaches only the sweep, which then
        // asks each run once to checkpoint and stop.
        .process_group(0)
        .arg("train")
        .arg("--quiet")
        .arg(&run.dir)
        .env("PANDA_RL_TORCH_THREADS", "1")
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("cannot start {}", opts.runner.display()))
}

/// Why the child `pid` failed: the reason it wrote to status.json, else the last error line
/// of its log (a run that could not even open leaves status.json as it was).
fn failure_reason(rd: &RunDir, pid: u32) -> Option<String> {
    if let Some(s) = Status::read(&rd.status()) {
        if s.state == RunState::Failed && s.pid == pid && s.reason.is_some() {
            return s.reason;
        }
    }
    let log = std::fs::read(rd.log()).ok()?;
    let tail = &log[log.len().saturating_sub(64 * 1024)..];
    String::from_utf8_lossy(tail)
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("error: ").map(str::to_string))
}

fn describe(s: &Option<Status>, total: u64) -> String {
    match s {
        None => format!("starting  0/{total}"),
        Some(s) => format!(
            "{}/{}  success {:>3.0}%  {:>6.0} steps/s  ETA {}{}",
            s.episode,
            total,
            100.0 * s.recent_success,
            s.steps_per_second,
            fmt_duration(s.eta_seconds),
            s.collapse_warning.map_or(String::new(), |w| format!(
                "  COLLAPSE WARNING: loss x{:.1} at episode {}",
                w.ratio, w.episode
            ))
        ),
    }
}

pub fn fmt_duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

/// Asks a child to stop: it checkpoints at the end of its current episode and exits 3.
fn request_stop(child: &Child) -> Result<()> {
    use nix::sys::signal::{kill, Signal};
    use nix::unistd::Pid;
    kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM)
        .with_context(|| format!("cannot signal run process {}", child.id()))
}

/// Kills a child and everything in its process group.
fn kill_group(child: &Child) {
    use nix::sys::signal::{killpg, Signal};
    use nix::unistd::Pid;
    let _ = killpg(Pid::from_raw(child.id() as i32), Signal::SIGKILL);
}

/// Runs every unfinished run of the sweep; returns one report per grid run, in grid order.
pub fn run_local(sweep: &Sweep, opts: &PoolOptions) -> Result<Vec<RunReport>> {
    let mut pool = Local::new(sweep, opts);
    pool.skip_finished();
    pool.log_start();
    loop {
        pool.notice_hangup();
        let stopping = opts.stop.load(Ordering::SeqCst);
        if stopping {
            pool.stop_runs();
        } else {
            pool.start_runs();
        }
        if pool.active.is_empty() && (pool.queue.is_empty() || stopping) {
            break;
        }
        pool.collect_exits()?;
        pool.poll_status();
        pool.log_progress();
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(pool.finish())
}

/// A local sweep under way: its display, the runs waiting and running, the reports so far.
struct Local<'a> {
    sweep: &'a Sweep,
    opts: &'a PoolOptions,
    multi: MultiProgress,
    attended: bool,
    overall: ProgressBar,
    line_style: ProgressStyle,
    reports: Vec<Option<RunReport>>,
    queue: std::collections::VecDeque<GridRun>,
    active: Vec<Active>,
    /// Without a terminal every line goes to stderr (the log) with the time since the start.
    logging: bool,
    started: Instant,
    last_log: Instant,
    last_poll: Instant,
}

impl<'a> Local<'a> {
    /// The display: one bar for the sweep, one line per running run.
    fn new(sweep: &'a Sweep, opts: &'a PoolOptions) -> Local<'a> {
        let draw = if opts.progress {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        let multi = MultiProgress::with_draw_target(draw);
        let attended = opts.progress && !multi.is_hidden();
        let overall = multi.add(ProgressBar::new(sweep.runs.len() as u64));
        overall.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30.green/white}] {pos}/{len} runs  {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        overall.set_prefix(sweep.spec.name.clone());
        let line_style =
            ProgressStyle::with_template("  {prefix:<40} {msg}").expect("valid template");
        let now = Instant::now();
        Local {
            sweep,
            opts,
            multi,
            attended,
            overall,
            line_style,
            reports: vec![None; sweep.runs.len()],
            queue: Default::default(),
            active: Vec::new(),
            logging: opts.unattended,
            started: now,
            last_log: now,
            last_poll: now - Duration::from_secs(10),
        }
    }

    /// Queues the unfinished runs; the finished ones are reported as skipped.
    fn skip_finished(&mut self) {
        for r in &self.sweep.runs {
            if Sweep::is_finished(r) {
                self.reports[r.index] = Some(report(r, RunOutcome::Skipped));
                self.overall.inc(1);
            } else {
                self.queue.push_back(r.clone());
            }
        }
        let skipped = ended(&self.reports);
        if skipped > 0 {
            self.overall
                .set_message(format!("{skipped} already finished"));
        }
        self.started = Instant::now();
    }

    fn plain(&self) -> bool {
        self.logging || !self.attended
    }

    fn say(&self, line: String) {
        use std::io::Write;
        if self.logging {
            let t = fmt_duration(self.started.elapsed().as_secs_f64());
            let _ = writeln!(std::io::stderr(), "[+{t}] {line}");
        } else if self.attended {
            self.multi.suspend(|| {
                let _ = writeln!(std::io::stderr(), "{line}");
            });
        } else if self.opts.progress {
            let _ = writeln!(std::io::stderr(), "{line}");
        }
    }

    fn log_start(&mut self) {
        if self.logging {
            self.say(format!(
                "sweep {} without a terminal: {} runs, {} already finished, {} at a time",
                self.sweep.spec.name,
                self.sweep.runs.len(),
                ended(&self.reports),
                self.opts.jobs.max(1)
            ));
        }
        self.last_log = Instant::now();
        self.last_poll = Instant::now() - Duration::from_secs(10);
    }

    /// SIGHUP: the terminal is gone, so no display, and stdout/stderr go to the log (if it
    /// cannot be opened there is no one left to tell; the runs go on either way).
    fn notice_hangup(&mut self) {
        if self.logging || !self.opts.hangup.load(Ordering::SeqCst) {
            return;
        }
        self.multi.set_draw_target(ProgressDrawTarget::hidden());
        let _ = redirect_output(&self.opts.log);
        self.logging = true;
        self.say(format!(
            "the terminal hung up (SIGHUP): sweep {} carries on without its display; \
             progress and the final summary are logged here ({} of {} runs finished)",
            self.sweep.spec.name,
            ended(&self.reports),
            self.sweep.runs.len()
        ));
    }

    /// Starts queued runs up to `jobs` at a time.
    fn start_runs(&mut self) {
        while self.active.len() < self.opts.jobs.max(1) {
            let Some(run) = self.queue.pop_front() else {
                break;
            };
            let child = match spawn(self.opts, &run) {
                Ok(c) => c,
                Err(e) => {
                    let log = RunDir::new(&run.dir).log();
                    self.say(format!("failed to start {}: {e:#}", run.dir.display()));
                    self.reports[run.index] = Some(report(
                        &run,
                        RunOutcome::Failed {
                            reason: format!("{e:#}"),
                            log,
                        },
                    ));
                    self.overall.inc(1);
                    continue;
                }
            };
            let bar = self.multi.add(ProgressBar::new_spinner());
            bar.set_style(self.line_style.clone());
            bar.set_prefix(format!(
                "{} {} seed{}",
                run.spec.task, run.spec.variant, run.spec.seed
            ));
            bar.set_message(describe(&None, run.spec.episodes));
            if self.plain() {
                self.say(format!("started {}", run.dir.display()));
            }
            self.active.push(Active {
                run,
                child,
                bar,
                signalled: None,
                killed: false,
            });
        }
    }

    /// Asks every running run to stop (SIGTERM), and kills those past the grace period.
    fn stop_runs(&mut self) {
        for i in 0..self.active.len() {
            if self.active[i].signalled.is_some() {
                continue;
            }
            if let Err(e) = request_stop(&self.active[i].child) {
                // It may have just exited; it is collected below either way.
                self.say(format!("warning: {e:#}"));
            }
            self.active[i].signalled = Some(Instant::now());
        }
        let grace = self.opts.grace;
        for i in 0..self.active.len() {
            let a = &self.active[i];
            let overdue = a.signalled.is_some_and(|t| t.elapsed() >= grace);
            if overdue && !a.killed {
                self.say(format!(
                    "{} did not stop within {} s of SIGTERM: killing it (its last checkpoint stands)",
                    a.run.dir.display(),
                    grace.as_secs_f64()
                ));
                kill_group(&a.child);
                self.active[i].killed = true;
            }
        }
    }

    /// Reports the runs that exited.
    fn collect_exits(&mut self) -> Result<()> {
        let mut i = 0;
        while i < self.active.len() {
            if let Some(exit) = self.active[i].child.try_wait()? {
                let a = self.active.swap_remove(i);
                let outcome = outcome(&a, exit, self.opts.grace);
                match &outcome {
                    RunOutcome::Failed { reason, log } => self.say(format!(
                        "FAILED {}: {reason} (log: {})",
                        a.run.dir.display(),
                        log.display()
                    )),
                    o if self.plain() => self.say(format!("{:?}: {}", o, a.run.dir.display())),
                    _ => {}
                }
                a.bar.finish_and_clear();
                self.multi.remove(&a.bar);
                self.overall.inc(1);
                self.reports[a.run.index] = Some(report(&a.run, outcome));
            } else {
                i += 1;
            }
        }
        Ok(())
    }

    /// Each running run's line shows its status file, twice a second.
    fn poll_status(&mut self) {
        if self.last_poll.elapsed() >= Duration::from_millis(500) {
            self.last_poll = Instant::now();
            for a in &self.active {
                let s = Status::read(&RunDir::new(&a.run.dir).status());
                a.bar.set_message(describe(&s, a.run.spec.episodes));
                a.bar.tick();
            }
        }
    }

    /// Without a terminal: a progress line per running run every LOG_EVERY.
    fn log_progress(&mut self) {
        if !(self.logging && self.last_log.elapsed() >= LOG_EVERY) {
            return;
        }
        self.last_log = Instant::now();
        let mut line = format!(
            "progress: {} of {} runs ended",
            ended(&self.reports),
            self.sweep.runs.len()
        );
        // A run this sweep has ended (failed, say) is not run again by it.
        let runs = super::remaining::progress_of(self.sweep);
        let left = super::remaining::remaining_of(&runs, |i| {
            self.reports.get(i).is_some_and(Option::is_some)
        });
        line.push_str(&left.log_suffix(self.opts.jobs));
        for a in &self.active {
            let s = Status::read(&RunDir::new(&a.run.dir).status());
            line.push_str(&format!(
                "\n    {} {} seed{}: {}",
                a.run.spec.task,
                a.run.spec.variant,
                a.run.spec.seed,
                describe(&s, a.run.spec.episodes)
            ));
        }
        self.say(line);
    }

    /// One report per grid run, in grid order (runs never started: not started).
    fn finish(self) -> Vec<RunReport> {
        self.overall.finish();
        self.sweep
            .runs
            .iter()
            .map(|r| {
                self.reports[r.index]
                    .clone()
                    .unwrap_or_else(|| report(r, RunOutcome::NotStarted))
            })
            .collect()
    }
}

/// How a run that exited ended.
fn outcome(a: &Active, exit: std::process::ExitStatus, grace: Duration) -> RunOutcome {
    let rd = RunDir::new(&a.run.dir);
    match exit.code() {
        None if a.killed => RunOutcome::Killed { grace },
        Some(0) => RunOutcome::Done,
        Some(3) => RunOutcome::Stopped,
        Some(c) if c == i32::from(crate::store::lock::BUSY_EXIT_CODE) => RunOutcome::Busy {
            holder: failure_reason(&rd, u32::MAX).unwrap_or_else(|| "another process".into()),
        },
        code => RunOutcome::Failed {
            reason: failure_reason(&rd, a.child.id()).unwrap_or_else(|| match code {
                Some(c) => format!("exit code {c}"),
                None => "killed by a signal".into(),
            }),
            log: rd.log(),
        },
    }
}

/// The table printed at the end of a sweep.
pub fn summary_table(reports: &[RunReport]) -> String {
    let mut out = format!(
        "{:<18} {:<22} {:>5}  {:<9} {:>12}  {}\n",
        "task", "variant", "seed", "state", "last eval", "folder"
    );
    for r in reports {
        let last_eval = crate::store::csv::read_csv(&RunDir::new(&r.dir).eval_csv())
            .ok()
            .and_then(|(_, rows)| rows.last().map(|row| (row[0].clone(), row[2].clone())))
            .map(|(ep, s)| format!("{s} @{ep}"))
            .unwrap_or_else(|| "-".into());
        let state = match &r.outcome {
            RunOutcome::Skipped => "finished",
            RunOutcome::Done => "done",
            RunOutcome::Stopped => "stopped",
            RunOutcome::Failed { .. } => "FAILED",
            RunOutcome::NotStarted => "pending",
            RunOutcome::Busy { .. } => "busy",
            RunOutcome::Killed { .. } => "killed",
        };
        out.push_str(&format!(
            "{:<18} {:<22} {:>5}  {:<9} {:>12}  {}\n",
            r.task,
            r.variant,
            r.seed,
            state,
            last_eval,
            r.dir.display()
        ));
        if let RunOutcome::Killed { grace } = &r.outcome {
            out.push_str(&format!(
                "    did not stop within {} s of SIGTERM and was killed; it resumes from its last checkpoint\n",
                grace.as_secs_f64()
            ));
        }
        if let RunOutcome::Busy { holder } = &r.outcome {
            out.push_str(&format!("    {holder}\n"));
        }
        if let RunOutcome::Failed { reason, log } = &r.outcome {
            out.push_str(&format!(
                "    reason: {reason}\n    log: {}\n",
                log.display()
            ));
        }
    }
    out
}
