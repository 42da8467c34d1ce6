//! The Slurm backend: a sweep as one job array.
//!
//! `submit` writes `<out>/slurm/array.sbatch` with one array task per unfinished run and
//! submits it. The array index is the run's grid index, so a task needs nothing but the sweep
//! file to find its run: it calls `runner sweep-task <out>/sweep.yaml --index <i>` ([`run_task`]),
//! which trains the run folder exactly as `runner train` does. Task logs are
//! `<out>/slurm/logs/%x_%A_%a.out` (appended across requeues); accepted submissions are
//! recorded in `<out>/slurm/submissions.jsonl`, which [`status_table`] joins with `squeue`.
//!
//! Stopping: Slurm's SIGTERM (scancel, requeue, time limit) and the warning signal before the
//! time limit make the run checkpoint at the end of its current episode and exit 3; after the
//! warning the task requeues itself, and a requeued or resubmitted task resumes exactly.

use super::config::RunSpec;
use super::run;
use super::sweep::{GridRun, Sweep};
use crate::store::run_folder::{RunDir, Status};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Seconds before the time limit at which a task is warned (SIGUSR1) by default.
pub const DEFAULT_WARN_SECONDS: u64 = 300;
/// Slurm's largest `--signal` lead time.
const MAX_WARN_SECONDS: u64 = 65535;

/// The `--backend slurm` knobs.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// Time limit per task in a Slurm format (`MM`, `HH:MM:SS`, `D-HH:MM`, ...).
    pub time: Option<String>,
    pub cpus_per_task: usize,
    /// Memory per node, e.g. `4G`.
    pub mem: Option<String>,
    /// At most this many tasks of the array at once (`%K`).
    pub array_limit: Option<usize>,
    /// Seconds before the time limit at which the task is told to checkpoint and requeue.
    pub warn_seconds: u64,
    /// Extra `#SBATCH` lines (`--account=x` or `#SBATCH --account=x`).
    pub sbatch_lines: Vec<String>,
    /// Job name (default: the sweep's name).
    pub job_name: Option<String>,
    /// The `runner` binary the tasks run (absolute; must be reachable from the nodes).
    pub runner: PathBuf,
}

impl SlurmOptions {
    pub fn new(runner: PathBuf) -> Self {
        SlurmOptions {
            partition: None,
            time: None,
            cpus_per_task: 1,
            mem: None,
            array_limit: None,
            warn_seconds: DEFAULT_WARN_SECONDS,
            sbatch_lines: Vec::new(),
            job_name: None,
            runner,
        }
    }

    /// Checks every knob; errors name the option and what was expected.
    pub fn validate(&self) -> Result<()> {
        if let Some(p) = &self.partition {
            if p.is_empty()
                || !p
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ','))
            {
                bail!("--partition: '{p}' is not a partition name (letters, digits, '_', '-', '.', ',' between several)");
            }
        }
        let limit = match &self.time {
            Some(t) => parse_time(t).map_err(|e| anyhow::anyhow!("--time: {e}"))?,
            None => None,
        };
        if self.cpus_per_task == 0 {
            bail!("--cpus-per-task: must be at least 1");
        }
        if let Some(m) = &self.mem {
            parse_mem(m).map_err(|e| anyhow::anyhow!("--mem: {e}"))?;
        }
        if self.array_limit == Some(0) {
            bail!("--array-limit: must be at least 1");
        }
        if self.warn_seconds == 0 || self.warn_seconds > MAX_WARN_SECONDS {
            bail!(
                "--warn-seconds: must be between 1 and {MAX_WARN_SECONDS}, got {}",
                self.warn_seconds
            );
        }
        if let Some(limit) = limit {
            if self.warn_seconds >= limit {
                bail!(
                    "--warn-seconds: the warning {} s before the time limit must come after the \
                     task starts, but --time {} is only {limit} s",
                    self.warn_seconds,
                    self.time.as_deref().unwrap_or_default()
                );
            }
        }
        for line in &self.sbatch_lines {
            sbatch_line(line)?;
        }
        if let Some(n) = &self.job_name {
            if n.is_empty() || !n.chars().all(is_plain_char) {
                bail!("--job-name: '{n}' must be letters, digits, '_', '-' or '.'");
            }
        }
        if !self.runner.is_absolute() {
            bail!(
                "the runner binary {} must be an absolute path",
                self.runner.display()
            );
        }
        Ok(())
    }
}

fn is_plain_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')
}

/// Seconds in a Slurm time limit; `None` for `infinite`/`unlimited`.
/// Formats: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S`.
pub fn parse_time(text: &str) -> Result<Option<u64>, String> {
    let t = text.trim();
    if t.eq_ignore_ascii_case("infinite") || t.eq_ignore_ascii_case("unlimited") {
        return Ok(None);
    }
    let bad = || {
        format!(
            "'{text}' is not a Slurm time limit (minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS)"
        )
    };
    let num = |s: &str| -> Result<u64, String> {
        if s.is_empty() || !s.chars().all(|c| c.is_ascii_digit()) {
            return Err(bad());
        }
        s.parse::<u64>().map_err(|_| bad())
    };
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(num(d)?), r),
        None => (None, t),
    };
    let parts: Vec<u64> = rest.split(':').map(num).collect::<Result<_, _>>()?;
    let seconds = match (days, parts.as_slice()) {
        (None, [m]) => m * 60,
        (None, [m, s]) => m * 60 + s,
        (None, [h, m, s]) | (Some(_), [h, m, s]) => h * 3600 + m * 60 + s,
        (Some(_), [h]) => h * 3600,
        (Some(_), [h, m]) => h * 3600 + m * 60,
        _ => return Err(bad()),
    } + days.unwrap_or(0) * 86400;
    if seconds == 0 {
        return Err(format!("'{text}' is zero; give a positive time limit"));
    }
    Ok(Some(seconds))
}

/// Megabytes in a Slurm memory size (`4096`, `4096M`, `4G`, ...).
fn parse_mem(text: &str) -> Result<u64, String> {
    let bad = || {
        format!("'{text}' is not a memory size (a number with an optional K, M, G or T, e.g. 4G)")
    };
    let t = text.trim();
    let (digits, factor_kb) = match t.chars().last() {
        Some('K' | 'k') => (&t[..t.len() - 1], 1),
        Some('M' | 'm') => (&t[..t.len() - 1], 1 << 10),
        Some('G' | 'g') => (&t[..t.len() - 1], 1 << 20),
        Some('T' | 't') => (&t[..t.len() - 1], 1 << 30),
        _ => (t, 1 << 10),
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit()) {
        return Err(bad());
    }
    let n: u64 = digits.parse().map_err(|_| bad())?;
    if n == 0 {
        return Err(format!("'{text}' is zero"));
    }
    Ok((n * factor_kb).div_ceil(1 << 10))
}

/// Options the script sets itself, with the knob to use instead (if any).
const MANAGED: &[(&str, &str, &str)] = &[
    (
        "array",
        "a",
        "the array holds the unfinished runs; use --array-limit for %K",
    ),
    (
        "output",
        "o",
        "task logs go to <out>/slurm/logs/%x_%A_%a.out",
    ),
    (
        "error",
        "e",
        "task logs go to <out>/slurm/logs/%x_%A_%a.out",
    ),
    ("open-mode", "", "logs are appended across requeues"),
    ("signal", "", "use --warn-seconds"),
    ("requeue", "", "tasks are always requeueable"),
    ("no-requeue", "", "tasks must be requeueable to resume"),
    ("chdir", "D", "tasks run in the sweep folder"),
    ("job-name", "J", "use --job-name"),
    ("ntasks", "n", "each array task is one process"),
    ("cpus-per-task", "c", "use --cpus-per-task"),
    ("time", "t", "use --time"),
    ("partition", "p", "use --partition"),
    ("mem", "", "use --mem"),
    ("parsable", "", "runner reads the job id itself"),
    (
        "comment",
        "",
        "runner tags the job with its submission token",
    ),
    ("wrap", "", "the script is the job"),
];

/// sbatch's short options that take no argument (they may be bundled: `-vt60` is `-v -t60`).
const SHORT_FLAGS: &str = "HhkOQsuvVW";

/// Why `token` (`--name[=v]`, `-x[v]`) names an option the script sets, if it does. A long
/// name counts if it is a managed name or an abbreviation of one (sbatch takes unambiguous
/// prefixes); short ones are read as getopt does, bundled flags first.
fn managed_option(token: &str) -> Option<&'static str> {
    if let Some(long) = token.strip_prefix("--") {
        let name = long.split('=').next().unwrap_or_default();
        if name.is_empty() {
            return None;
        }
        return MANAGED
            .iter()
            .find(|(l, _, _)| l.starts_with(name))
            .map(|(_, _, why)| *why);
    }
    let bundle = token.strip_prefix('-')?;
    for c in bundle.chars() {
        if let Some((_, _, why)) = MANAGED
            .iter()
            .find(|(_, s, _)| s.len() == 1 && s.starts_with(c))
        {
            return Some(why);
        }
        if !SHORT_FLAGS.contains(c) {
            // The rest of the token is this option's argument.
            return None;
        }
    }
    None
}

/// An extra line as it goes into the script (`#SBATCH --x=y`), or why it cannot.
fn sbatch_line(line: &str) -> Result<String> {
    let bad = |why: &str| anyhow::anyhow!("--sbatch-line '{line}': {why}");
    if line.contains(['\n', '\r']) {
        return Err(bad("must be one line"));
    }
    let body = line.trim();
    let body = body.strip_prefix("#SBATCH").unwrap_or(body).trim();
    if !body.starts_with('-') || body.len() < 2 {
        return Err(bad("give an sbatch option such as --account=NAME"));
    }
    // sbatch reads every option of an #SBATCH line; check each one.
    for token in body.split_whitespace().filter(|t| t.starts_with('-')) {
        if let Some(why) = managed_option(token) {
            return Err(bad(&format!("runner sets this option itself ({why})")));
        }
    }
    Ok(format!("#SBATCH {body}"))
}

/// Array indices as Slurm's `--array` value: `0,3,5-7`, then `%K` for a concurrency limit.
pub fn array_spec(indices: &[usize], limit: Option<usize>) -> String {
    let sorted: BTreeSet<usize> = indices.iter().copied().collect();
    let mut parts: Vec<String> = Vec::new();
    let mut iter = sorted.into_iter().peekable();
    while let Some(start) = iter.next() {
        let mut end = start;
        while iter.peek() == Some(&(end + 1)) {
            end = iter.next().unwrap_or(end);
        }
        parts.push(if end == start {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
    }
    let mut s = parts.join(",");
    if let Some(k) = limit {
        s.push_str(&format!("%{k}"));
    }
    s
}

/// The digest of a sweep file's bytes that a task checks before it maps its index to a run.
pub fn sweep_digest(bytes: &[u8]) -> String {
    format!("{:016x}", crate::store::codec::hash_bytes(bytes))
}

/// Files of the Slurm backend inside a sweep folder.
pub struct SlurmDir {
    pub root: PathBuf,
}

impl SlurmDir {
    pub fn new(out: &Path) -> Self {
        SlurmDir {
            root: out.join("slurm"),
        }
    }
    pub fn script(&self) -> PathBuf {
        self.root.join("array.sbatch")
    }
    pub fn logs(&self) -> PathBuf {
        self.root.join("logs")
    }
    pub fn submissions(&self) -> PathBuf {
        self.root.join("submissions.jsonl")
    }
    pub fn intents(&self) -> PathBuf {
        self.root.join("intents.jsonl")
    }
    /// The script of the array whose task 0 is grid index `offset`.
    pub fn script_at(&self, offset: usize) -> PathBuf {
        if offset == 0 {
            self.script()
        } else {
            self.root.join(format!("array_{offset}.sbatch"))
        }
    }
}

/// One accepted submission, a line of `submissions.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    pub job_id: String,
    /// Grid indices of the array's runs.
    pub indices: Vec<usize>,
    pub sweep_digest: String,
    /// Seconds since the Unix epoch.
    pub submitted: u64,
    /// The tag in the job's `--comment` (`panda-rl:<token>`); empty in older records.
    #[serde(default)]
    pub token: String,
    /// Grid index of array task 0: a grid larger than MaxArraySize is split into arrays.
    #[serde(default)]
    pub offset: usize,
}

impl Submission {
    /// (array job id, array task id) of grid index `i` in this submission.
    pub fn task_key(&self, i: usize) -> (String, usize) {
        (self.job_id.clone(), i - self.offset.min(i))
    }
}

/// A submission about to be made, recorded (and synced) before sbatch runs, so that a job
/// queued by an sbatch that then failed, or whose record could not be written, is found again
/// (through its `--comment`) instead of submitted twice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Intent {
    pub token: String,
    pub indices: Vec<usize>,
    pub offset: usize,
    pub sweep_digest: String,
    pub created: u64,
    /// Written by a later line of the same token once squeue showed no job with its tag.
    #[serde(default)]
    pub resolved: Option<String>,
}

/// The `--comment` an array is tagged with.
pub fn comment_tag(token: &str) -> String {
    format!("panda-rl:{token}")
}

/// The intents (the latest line per token, in order of first appearance).
pub fn read_intents(out: &Path) -> Result<Vec<Intent>> {
    let path = SlurmDir::new(out).intents();
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let mut v: Vec<Intent> = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        let it: Intent = serde_json::from_str(l).with_context(|| {
            format!(
                "{}: line {}: not a submission intent",
                path.display(),
                i + 1
            )
        })?;
        match v.iter_mut().find(|x| x.token == it.token) {
            Some(x) => *x = it,
            None => v.push(it),
        }
    }
    Ok(v)
}

fn append_line(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    let mut line = serde_json::to_string(value)?;
    line.push('\n');
    f.write_all(line.as_bytes())
        .and_then(|()| f.sync_all())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Array job ids by the `panda-rl:` tag in their comment, from `squeue --me`.
fn jobs_by_tag() -> Result<BTreeMap<String, String>> {
    let squeue = find_program("squeue", "cannot look up the sweep's jobs")?;
    let out = Command::new(&squeue)
        .args(["-h", "--me", "-t", "all", "-o", "%F|%k"])
        .stdin(std::process::Stdio::null())
        .output()
        .with_context(|| format!("cannot run {}", squeue.display()))?;
    if !out.status.success() {
        bail!(
            "squeue failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let mut m = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        if let Some((job, comment)) = line.trim().split_once('|') {
            if let Some(token) = comment.strip_prefix("panda-rl:") {
                m.insert(token.to_string(), job.to_string());
            }
        }
    }
    Ok(m)
}

/// Records the jobs of intents that have none yet, found in squeue by their tag; an intent
/// whose tag squeue does not show is closed (its sbatch queued nothing, or its job ended).
/// Returns a warning per job found this way, or why intents stay open.
pub fn reconcile(out: &Path, subs: &mut Vec<Submission>) -> Result<Vec<String>> {
    let open: Vec<Intent> = read_intents(out)?
        .into_iter()
        .filter(|i| i.resolved.is_none() && !subs.iter().any(|s| s.token == i.token))
        .collect();
    if open.is_empty() {
        return Ok(Vec::new());
    }
    let tags = match jobs_by_tag() {
        Ok(t) => t,
        Err(e) => {
            return Ok(vec![format!(
                "cannot tell whether {} earlier submission(s) were queued ({e:#}); \
                 their jobs, if any, are not shown",
                open.len()
            )])
        }
    };
    let mut warnings = Vec::new();
    for i in open {
        match tags.get(&i.token) {
            Some(job) => {
                let s = Submission {
                    job_id: job.clone(),
                    indices: i.indices.clone(),
                    sweep_digest: i.sweep_digest.clone(),
                    submitted: i.created,
                    token: i.token.clone(),
                    offset: i.offset,
                };
                record_submission(out, &s)?;
                warnings.push(format!(
                    "array job {job} (comment {}) was queued by an earlier submission that did not \
                     record it; recorded it now",
                    comment_tag(&i.token)
                ));
                subs.push(s);
            }
            None => append_line(
                &SlurmDir::new(out).intents(),
                &Intent {
                    resolved: Some("squeue shows no job with its tag".into()),
                    ..i
                },
            )?,
        }
    }
    Ok(warnings)
}

pub fn read_submissions(out: &Path) -> Result<Vec<Submission>> {
    let path = SlurmDir::new(out).submissions();
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).with_context(|| {
                format!(
                    "{}: line {}: not a submission record",
                    path.display(),
                    i + 1
                )
            })
        })
        .collect()
}

fn record_submission(out: &Path, s: &Submission) -> Result<()> {
    append_line(&SlurmDir::new(out).submissions(), s)
}

/// Slurm's default MaxArraySize (array task ids are below it).
pub const DEFAULT_MAX_ARRAY_SIZE: usize = 1001;

/// The cluster's MaxArraySize: `PANDA_RL_MAX_ARRAY_SIZE`, else `scontrol show config`, else
/// Slurm's default.
pub fn max_array_size() -> usize {
    if let Some(n) = std::env::var("PANDA_RL_MAX_ARRAY_SIZE")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|n| *n > 0)
    {
        return n;
    }
    Command::new("scontrol")
        .args(["show", "config"])
        .stdin(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| parse_max_array_size(&String::from_utf8_lossy(&o.stdout)))
        .unwrap_or(DEFAULT_MAX_ARRAY_SIZE)
}

/// `MaxArraySize = N` from `scontrol show config` output.
pub fn parse_max_array_size(config: &str) -> Option<usize> {
    config.lines().find_map(|l| {
        let (k, v) = l.split_once('=')?;
        (k.trim() == "MaxArraySize")
            .then(|| v.trim().parse().ok())
            .flatten()
            .filter(|n: &usize| *n > 0)
    })
}

/// Splits grid indices into arrays whose task ids (index - offset) stay below `max`:
/// (offset, grid indices) per array. Offsets are multiples of `max`, so below it the array
/// task id is the grid index.
pub fn split_arrays(indices: &[usize], max: usize) -> Vec<(usize, Vec<usize>)> {
    let sorted: BTreeSet<usize> = indices.iter().copied().collect();
    let mut out: Vec<(usize, Vec<usize>)> = Vec::new();
    for i in sorted {
        let offset = i - i % max.max(1);
        match out.last_mut() {
            Some((o, v)) if *o == offset => v.push(i),
            _ => out.push((offset, vec![i])),
        }
    }
    out
}

/// A program on PATH, or an error naming it and what it is for.
fn find_program(name: &str, purpose: &str) -> Result<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        let p = dir.join(name);
        if std::fs::metadata(&p).is_ok_and(|m| m.is_file()) {
            return Ok(p);
        }
    }
    bail!(
        "{name} not found on PATH ({}): {purpose}",
        std::env::var("PATH").unwrap_or_default()
    )
}

/// One array task as `squeue` sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskView {
    pub state: String,
    pub reason: String,
}

impl TaskView {
    /// Held: it will not run until someone releases it (`scontrol release`), and it must not
    /// be submitted again either.
    pub fn is_held(&self) -> bool {
        matches!(self.state.as_str(), "REQUEUE_HOLD" | "SPECIAL_EXIT")
            || (self.state == "PENDING"
                && matches!(self.reason.as_str(), "JobHeldAdmin" | "JobHeldUser"))
    }

    /// Queued, running or on its way out; a task in a final state (or gone) is not. A held
    /// task counts as queued.
    pub fn is_active(&self) -> bool {
        !matches!(
            self.state.as_str(),
            "COMPLETED"
                | "FAILED"
                | "CANCELLED"
                | "TIMEOUT"
                | "NODE_FAIL"
                | "PREEMPTED"
                | "OUT_OF_MEMORY"
                | "BOOT_FAIL"
                | "DEADLINE"
                | "REVOKED"
        )
    }

    fn describe(&self) -> String {
        if self.is_held() {
            return if self.state == "PENDING" {
                format!("HELD ({})", self.reason)
            } else {
                format!("HELD ({})", self.state)
            };
        }
        if self.reason.is_empty() || self.reason == "None" || self.state != "PENDING" {
            self.state.clone()
        } else {
            format!("{} ({})", self.state, self.reason)
        }
    }
}

/// The scheduler's view of array tasks: (array job id, array index) -> task.
pub type SchedulerView = BTreeMap<(String, usize), TaskView>;

/// Parses `squeue -h -r -o '%F|%K|%T|%r'` output; lines of non-array jobs are skipped.
pub fn parse_squeue(text: &str) -> SchedulerView {
    let mut view = SchedulerView::new();
    for line in text.lines() {
        let f: Vec<&str> = line.trim().split('|').collect();
        if let [job, index, state, reason] = f.as_slice() {
            if let Ok(i) = index.parse::<usize>() {
                view.insert(
                    (job.to_string(), i),
                    TaskView {
                        state: state.to_string(),
                        reason: reason.to_string(),
                    },
                );
            }
        }
    }
    view
}

/// Asks `squeue` (all states, one line per array task) about these array jobs. Jobs the
/// controller has forgotten are simply absent.
pub fn query_scheduler(job_ids: &[String]) -> Result<SchedulerView> {
    if job_ids.is_empty() {
        return Ok(SchedulerView::new());
    }
    let squeue = find_program("squeue", "cannot ask Slurm about the sweep's jobs")?;
    let out = Command::new(&squeue)
        .args(["-h", "-r", "-t", "all", "-o", "%F|%K|%T|%r", "-j"])
        .arg(job_ids.join(","))
        .output()
        .with_context(|| format!("cannot run {}", squeue.display()))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        // A single job id the controller no longer knows is an error to squeue.
        if stderr.contains("Invalid job id") {
            return Ok(SchedulerView::new());
        }
        let lines: Vec<&str> = stderr
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        bail!("squeue failed ({}): {}", out.status, lines.join("; "));
    }
    Ok(parse_squeue(&String::from_utf8_lossy(&out.stdout)))
}

/// The latest submission of each grid index: index -> (array job id, array task id).
fn latest_jobs(subs: &[Submission]) -> BTreeMap<usize, (String, usize)> {
    let mut m = BTreeMap::new();
    for s in subs {
        for &i in &s.indices {
            m.insert(i, s.task_key(i));
        }
    }
    m
}

fn unique_jobs(subs: &[Submission]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for s in subs {
        if !v.contains(&s.job_id) {
            v.push(s.job_id.clone());
        }
    }
    v
}

/// Paths in `#SBATCH` lines cannot be quoted, and `%` is a filename pattern there.
fn check_sbatch_path(p: &Path) -> Result<()> {
    let s = p.to_string_lossy();
    if let Some(c) = s
        .chars()
        .find(|c| c.is_whitespace() || c.is_control() || matches!(c, '%' | '"' | '\'' | '\\'))
    {
        bail!(
            "the sweep folder {s} contains {c:?}, which an #SBATCH line cannot carry; \
             choose an `out` folder without spaces, quotes, backslashes or '%'"
        );
    }
    Ok(())
}

fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What goes into one array script.
pub struct ScriptPlan<'a> {
    pub sweep_name: &'a str,
    /// The sweep folder, absolute.
    pub out: &'a Path,
    pub indices: &'a [usize],
    /// Grid index of array task 0 (see [`split_arrays`]).
    pub offset: usize,
    pub digest: &'a str,
    pub opts: &'a SlurmOptions,
}

/// The sbatch array script.
pub fn render_script(plan: &ScriptPlan) -> String {
    let o = plan.opts;
    let name = o.job_name.clone().unwrap_or_else(|| {
        plan.sweep_name
            .chars()
            .map(|c| if is_plain_char(c) { c } else { '_' })
            .collect()
    });
    let out = plan.out.display().to_string();
    let sd = SlurmDir::new(plan.out);
    let mut s = String::new();
    s.push_str("#!/bin/bash\n");
    s.push_str(&format!(
        "# Written by `runner sweep --backend slurm` for sweep {:?} in {out}.\n\
         # One array task per unfinished run; the array index is the run's index in the sweep\n\
         # grid (`runner sweep status {out}` lists them). Resubmitting the sweep submits only\n\
         # unfinished runs; partial runs resume from their checkpoints.\n",
        plan.sweep_name
    ));
    let mut line = |l: String| s.push_str(&format!("#SBATCH {l}\n"));
    line(format!("--job-name={name}"));
    let tasks: Vec<usize> = plan.indices.iter().map(|i| i - plan.offset).collect();
    line(format!("--array={}", array_spec(&tasks, o.array_limit)));
    line(format!("--output={}/%x_%A_%a.out", sd.logs().display()));
    line("--open-mode=append".into());
    line("--ntasks=1".into());
    line(format!("--cpus-per-task={}", o.cpus_per_task));
    if let Some(t) = &o.time {
        line(format!("--time={}", t.trim()));
    }
    if let Some(p) = &o.partition {
        line(format!("--partition={p}"));
    }
    if let Some(m) = &o.mem {
        line(format!("--mem={}", m.trim()));
    }
    line(format!("--signal=B:USR1@{}", o.warn_seconds));
    line("--requeue".into());
    line(format!("--chdir={out}"));
    for l in &o.sbatch_lines {
        // Validated before rendering.
        if let Ok(l) = sbatch_line(l) {
            s.push_str(&l);
            s.push('\n');
        }
    }
    s.push_str(&format!(
        r#"
set -u
# One LibTorch thread per run, as with the local backend: same seed, same bytes.
export PANDA_RL_TORCH_THREADS=1
runner={runner}
sweep={sweep}
task="${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"
echo "[$(date '+%F %T')] array task $task (job $SLURM_JOB_ID, restart ${{SLURM_RESTART_COUNT:-0}}) on $(hostname)"

# The warning before the time limit (USR1) and Slurm's SIGTERM (scancel, requeue, time limit)
# both make the run checkpoint at the end of its current episode and exit 3. SIGTERM is passed
# on as USR1: the run gets Slurm's SIGTERM itself too, and a second SIGTERM would mean "now".
pid=""
warned=0
trap 'warned=1; [ -n "$pid" ] && kill -USR1 "$pid" 2>/dev/null' USR1
trap '[ -n "$pid" ] && kill -USR1 "$pid" 2>/dev/null' TERM
"$runner" sweep-task "$sweep" --index {index} --digest {digest} &
pid=$!
while :; do
  wait "$pid"
  rc=$?
  kill -0 "$pid" 2>/dev/null || break
done
echo "[$(date '+%F %T')] array task $task: exit code $rc"
if [ "$rc" -eq 3 ] && [ "$warned" -eq 1 ]; then
  echo "[$(date '+%F %T')] checkpointed before the time limit: requeueing $task"
  scontrol requeue "$task" ||
    echo "[$(date '+%F %T')] could not requeue $task: submit the sweep again to resume it"
fi
exit "$rc"
"#,
        runner = sh_quote(&o.runner.display().to_string()),
        sweep = sh_quote(&plan.out.join("sweep.yaml").display().to_string()),
        digest = plan.digest,
        index = if plan.offset == 0 {
            "\"$SLURM_ARRAY_TASK_ID\"".to_string()
        } else {
            format!("\"$((SLURM_ARRAY_TASK_ID + {}))\"", plan.offset)
        },
    ));
    s
}

/// What [`submit`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum SubmitOutcome {
    /// Every run is finished or has a queued or running task: nothing submitted.
    NothingToDo,
    /// `--emit-only`: the scripts are written, not submitted.
    Emitted { scripts: Vec<PathBuf> },
    /// (array job id, script) per array.
    Submitted { jobs: Vec<(String, PathBuf)> },
}

#[derive(Debug, Clone, PartialEq)]
pub struct SubmitReport {
    pub outcome: SubmitOutcome,
    /// Grid indices submitted (or emitted).
    pub indices: Vec<usize>,
    /// How many arrays they were split into (MaxArraySize).
    pub arrays: usize,
    pub finished: usize,
    /// Unfinished runs left out because an earlier task of theirs is still queued, running or
    /// held.
    pub queued: Vec<usize>,
    pub warnings: Vec<String>,
}

impl SubmitReport {
    /// What `runner sweep --backend slurm` prints.
    pub fn describe(&self, sweep: &Sweep) -> String {
        let mut s = String::new();
        for w in &self.warnings {
            s.push_str(&format!("warning: {w}\n"));
        }
        let total = sweep.runs.len();
        s.push_str(&format!(
            "sweep {}: {total} runs, {} finished, {} queued or running, {} in this array",
            sweep.spec.name,
            self.finished,
            self.queued.len(),
            self.indices.len()
        ));
        if self.arrays > 1 {
            s.push_str(&format!(
                " (grid indices {}, split into {} arrays below the cluster's MaxArraySize)",
                array_spec(&self.indices, None),
                self.arrays
            ));
        } else if !self.indices.is_empty() {
            s.push_str(&format!(" (--array={})", array_spec(&self.indices, None)));
        }
        s.push('\n');
        match &self.outcome {
            SubmitOutcome::NothingToDo => s.push_str("nothing to submit\n"),
            SubmitOutcome::Emitted { scripts } => {
                for script in scripts {
                    s.push_str(&format!(
                        "wrote {} (not submitted: `sbatch {}` submits it, unrecorded, so \
                         `runner sweep status` will not show its tasks)\n",
                        script.display(),
                        script.display()
                    ));
                }
            }
            SubmitOutcome::Submitted { jobs } => {
                for (job_id, script) in jobs {
                    s.push_str(&format!(
                        "submitted array job {job_id} ({})\n",
                        script.display()
                    ));
                }
                s.push_str(&format!(
                    "logs: {}\nstatus: runner sweep status {}\n",
                    SlurmDir::new(&sweep.out).logs().display(),
                    sweep.out.display()
                ));
            }
        }
        s
    }
}

fn unix_seconds() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// A token no other submission uses: the sweep digest's head, the time and the pid.
fn new_token(digest: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!(
        "{}-{nanos:x}-{}",
        &digest[..digest.len().min(8)],
        std::process::id()
    )
}

/// Writes the array scripts for the sweep's unfinished runs and submits them with sbatch
/// (unless `emit_only`). Run folders are checked (`Sweep::check_existing`) by the caller.
/// Nothing is written when sbatch is missing. Each array is recorded as an intent before
/// sbatch runs and tagged `--comment=panda-rl:<token>`; earlier intents without a recorded job
/// are first looked up in squeue by that tag, so a job is never submitted twice because an
/// sbatch timed out after queueing it or its record could not be written.
pub fn submit(sweep: &Sweep, opts: &SlurmOptions, emit_only: bool) -> Result<SubmitReport> {
    opts.validate()?;
    let sbatch = if emit_only {
        None
    } else {
        Some(find_program(
            "sbatch",
            "the Slurm backend submits with sbatch; run this on a machine that can submit jobs, \
             or pass --emit-only to only write the script",
        )?)
    };
    let out = std::path::absolute(&sweep.out)
        .with_context(|| format!("cannot resolve {}", sweep.out.display()))?;
    check_sbatch_path(&out)?;
    let digest = sweep_digest(sweep.text.as_bytes());
    let mut subs = read_submissions(&out)?;
    let mut warnings = if emit_only {
        Vec::new()
    } else {
        reconcile(&out, &mut subs)?
    };

    // Earlier tasks still queued, running or held keep their runs; the sweep file must not
    // change under them, since they map their index to a run through it.
    let mut active: BTreeSet<usize> = BTreeSet::new();
    if !subs.is_empty() {
        match query_scheduler(&unique_jobs(&subs)) {
            Ok(view) => {
                for s in &subs {
                    let mut live = Vec::new();
                    for &i in &s.indices {
                        let key = s.task_key(i);
                        let Some(t) = view.get(&key).filter(|t| t.is_active()) else {
                            continue;
                        };
                        if t.is_held() {
                            warnings.push(format!(
                                "run {i}: task {}_{} is {}; it is not submitted again: \
                                 `scontrol release {}_{}` lets it run",
                                key.0,
                                key.1,
                                t.describe(),
                                key.0,
                                key.1
                            ));
                        }
                        live.push(i);
                    }
                    if !live.is_empty() && s.sweep_digest != digest {
                        bail!(
                            "array job {} of this sweep still has tasks queued or running ({}) that \
                             read {}, and {} differs from it now; wait for them or `scancel {}`, then submit again",
                            s.job_id,
                            array_spec(&live, None),
                            out.join("sweep.yaml").display(),
                            sweep.source.display(),
                            s.job_id
                        );
                    }
                    active.extend(live);
                }
            }
            Err(e) => warnings.push(format!(
                "cannot ask the scheduler which earlier tasks are still queued ({e:#}); \
                 submitting every unfinished run (a duplicate task finds its run locked or finished and exits)"
            )),
        }
    }
    let mut indices = Vec::new();
    let mut queued = Vec::new();
    let mut finished = 0;
    for r in &sweep.runs {
        if Sweep::is_finished(r) {
            finished += 1;
        } else if active.contains(&r.index) {
            queued.push(r.index);
        } else {
            indices.push(r.index);
        }
    }
    let arrays = split_arrays(&indices, max_array_size());
    let report = |outcome, warnings: &Vec<String>| SubmitReport {
        outcome,
        indices: indices.clone(),
        arrays: arrays.len(),
        finished,
        queued: queued.clone(),
        warnings: warnings.clone(),
    };
    if indices.is_empty() {
        return Ok(report(SubmitOutcome::NothingToDo, &warnings));
    }

    sweep.materialise()?;
    let sd = SlurmDir::new(&out);
    std::fs::create_dir_all(sd.logs())
        .with_context(|| format!("cannot create {}", sd.logs().display()))?;
    let mut scripts = Vec::new();
    for (offset, part) in &arrays {
        let script = render_script(&ScriptPlan {
            sweep_name: &sweep.spec.name,
            out: &out,
            indices: part,
            offset: *offset,
            digest: &digest,
            opts,
        });
        let path = sd.script_at(*offset);
        crate::store::files::write_atomic(&path, script.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
        scripts.push(path);
    }
    let Some(sbatch) = sbatch else {
        return Ok(report(SubmitOutcome::Emitted { scripts }, &warnings));
    };

    let mut jobs = Vec::new();
    for ((offset, part), script) in arrays.iter().zip(&scripts) {
        let intent = Intent {
            token: new_token(&digest),
            indices: part.clone(),
            offset: *offset,
            sweep_digest: digest.clone(),
            created: unix_seconds(),
            resolved: None,
        };
        append_line(&sd.intents(), &intent).context("nothing was submitted")?;
        let job_id = sbatch_one(&sbatch, script, &out, &intent, &mut warnings).map_err(|e| {
            if jobs.is_empty() {
                e
            } else {
                e.context(format!(
                    "array job(s) {} of this sweep were submitted and recorded before this one",
                    jobs.iter()
                        .map(|(j, _): &(String, PathBuf)| j.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            }
        })?;
        let record = Submission {
            job_id: job_id.clone(),
            indices: part.clone(),
            sweep_digest: digest.clone(),
            submitted: unix_seconds(),
            token: intent.token.clone(),
            offset: *offset,
        };
        if let Err(e) = record_submission(&out, &record) {
            println!("submitted array job {job_id} ({})", script.display());
            bail!(
                "sbatch queued array job {job_id}, but recording it in {} failed: {e:#}\n\
                 the job runs; `scancel {job_id}` cancels it. Left alone, the next \
                 `runner sweep --backend slurm` finds it by its comment {} and records it \
                 instead of submitting its runs again",
                sd.submissions().display(),
                comment_tag(&intent.token)
            );
        }
        jobs.push((job_id, script.clone()));
    }
    Ok(report(SubmitOutcome::Submitted { jobs }, &warnings))
}

/// Runs sbatch for one array tagged with the intent's token; returns its job id. When sbatch
/// fails, squeue is asked for the tag: a job it queued anyway (a timeout after queueing) is
/// taken, and otherwise the error says that nothing was submitted.
fn sbatch_one(
    sbatch: &Path,
    script: &Path,
    out: &Path,
    intent: &Intent,
    warnings: &mut Vec<String>,
) -> Result<String> {
    let tag = comment_tag(&intent.token);
    let res = Command::new(sbatch)
        .arg("--parsable")
        .arg(format!("--comment={tag}"))
        .arg(script)
        .current_dir(out)
        .stdin(std::process::Stdio::null())
        .output()
        .with_context(|| format!("cannot run {}", sbatch.display()))?;
    let stdout = String::from_utf8_lossy(&res.stdout);
    let stderr = String::from_utf8_lossy(&res.stderr);
    if !res.status.success() {
        return match jobs_by_tag() {
            Ok(tags) => match tags.get(&intent.token) {
                Some(job) => {
                    warnings.push(format!(
                        "sbatch failed ({}: {}) but queued array job {job} (comment {tag}) anyway; \
                         recorded it",
                        res.status,
                        stderr.trim()
                    ));
                    Ok(job.clone())
                }
                None => bail!(
                    "sbatch rejected {} ({}): {}\nsqueue shows no job with comment {tag}: nothing \
                     was submitted and no run has trained (new run folders hold only their run.yaml); \
                     fix the options and run the same command again",
                    script.display(),
                    res.status,
                    stderr.trim()
                ),
            },
            Err(e) => bail!(
                "sbatch failed for {} ({}): {}\ncannot tell whether it queued the array anyway \
                 ({e:#}); `squeue --me -o '%F %k'` shows a job with comment {tag} if it did. \
                 Running the same command again looks for it first and does not submit it twice",
                script.display(),
                res.status,
                stderr.trim()
            ),
        };
    }
    // `--parsable` prints "<job id>" or "<job id>;<cluster>".
    let job_id = stdout
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    if job_id.is_empty() || !job_id.chars().all(|c| c.is_ascii_digit()) {
        bail!(
            "sbatch accepted {} but printed no job id (stdout: '{}', stderr: '{}'); \
             the next `runner sweep --backend slurm` looks for its comment {tag} in squeue",
            script.display(),
            stdout.trim(),
            stderr.trim()
        );
    }
    Ok(job_id)
}

/// What one array task did.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskOutcome {
    Done,
    /// The run was finished before the task started.
    AlreadyFinished,
    /// Another process holds the run folder's lock (its description).
    Busy(String),
    /// Stopped by a signal with a checkpoint; a requeued or resubmitted task resumes.
    Stopped {
        episode: u64,
    },
}

impl TaskOutcome {
    /// 0: nothing left to do here, 3: stopped with a checkpoint, 4: another process holds
    /// the run (Slurm shows the task FAILED, not COMPLETED, while the run is unfinished).
    pub fn exit_code(&self) -> u8 {
        match self {
            TaskOutcome::Stopped { .. } => 3,
            TaskOutcome::Busy(_) => crate::store::lock::BUSY_EXIT_CODE,
            _ => 0,
        }
    }
}

/// A line for the task's Slurm log (stderr, unless `main` prints it anyway) and `train.log`.
fn log_line(dir: &Path, text: &str, to_stderr: bool) {
    if to_stderr {
        eprintln!("{text}");
    }
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(RunDir::new(dir).log())
    {
        let _ = writeln!(f, "{text}");
    }
}

/// `runner sweep-task <out>/sweep.yaml --index <i>`: maps the array index to its run through the
/// sweep file and trains it like `runner train` (exit codes 0 / 3 / 1). `digest`, when given,
/// must match the sweep file (the file the array was submitted with).
pub fn run_task(sweep_file: &Path, index: usize, digest: Option<&str>) -> Result<TaskOutcome> {
    // Stop requests count from the first moment; the run checks them before its first episode.
    let stop = run::install_stop_handlers()?;
    let bytes = std::fs::read(sweep_file)
        .with_context(|| format!("cannot read sweep file {}", sweep_file.display()))?;
    if let Some(want) = digest {
        let have = sweep_digest(&bytes);
        if have != want {
            bail!(
                "{} changed since this array was submitted (digest {have}, the job expects {want}), \
                 so index {index} may name another run now: refusing to train; \
                 submit the sweep again with `runner sweep <file> --backend slurm`",
                sweep_file.display()
            );
        }
    }
    let out = sweep_file.parent().unwrap_or(Path::new("."));
    let text = String::from_utf8(bytes)
        .with_context(|| format!("{} is not UTF-8 text", sweep_file.display()))?;
    let sweep = Sweep::parse(
        &text,
        &sweep_file.display().to_string(),
        sweep_file,
        Some(out),
    )?;
    let n = sweep.runs.len();
    let Some(run) = sweep.runs.get(index) else {
        bail!(
            "array index {index} is outside the grid of {} (its {n} runs have indices 0 to {})",
            sweep_file.display(),
            n.saturating_sub(1)
        );
    };
    prepare_folder(run)?;

    let me = crate::store::run_folder::holder_description();
    if Sweep::is_finished(run) {
        return Ok(TaskOutcome::AlreadyFinished);
    }
    let from = Sweep::run_state(run).map_or(0, |s| s.episode);
    log_line(
        &run.dir,
        &format!(
            "{me}: array index {index} -> {} {} seed {} ({}), {}",
            run.spec.task,
            run.spec.variant,
            run.spec.seed,
            run.dir.display(),
            if from > 0 {
                format!("resuming after episode {from}")
            } else {
                "starting".into()
            }
        ),
        true,
    );
    crate::system::configure_torch_threads(None);
    let opts = run::TrainOptions {
        progress: false,
        until: None,
        stop: Some(stop),
        restart: false,
    };
    let result = run::train(&run.dir, &opts);
    if let Some(e) = result.as_ref().err() {
        let holder = if let Some(busy) = e.downcast_ref::<crate::store::lock::RunBusy>() {
            Some(busy.holder.clone())
        } else {
            e.downcast_ref::<crate::store::lock::LockLost>()
                .map(|l| format!("lost the lock: train.lock {}", l.now))
        };
        if let Some(holder) = holder {
            log_line(
                &run.dir,
                &format!(
                    "{me}: left the run to {holder} (exit code {})",
                    crate::store::lock::BUSY_EXIT_CODE
                ),
                false,
            );
            return Ok(TaskOutcome::Busy(holder));
        }
    }
    let line = match &result {
        Ok(run::Outcome::Done) => format!("{me}: done: {}", run.dir.display()),
        Ok(run::Outcome::Stopped { episode }) => format!(
            "{me}: stopped after episode {episode} with a checkpoint (a requeued or resubmitted task resumes)"
        ),
        Err(e) => format!("{me}: error: {e:#}"),
    };
    // `main` prints an error itself.
    log_line(&run.dir, &line, result.is_ok());
    Ok(match result? {
        run::Outcome::Done => TaskOutcome::Done,
        run::Outcome::Stopped { episode } => TaskOutcome::Stopped { episode },
    })
}

/// Writes a missing `run.yaml`; refuses a folder that holds another spec.
fn prepare_folder(run: &GridRun) -> Result<()> {
    let p = RunDir::new(&run.dir).spec();
    if crate::store::files::present(&p)? {
        let existing = RunSpec::load(&p)?;
        if existing != run.spec {
            bail!(
                "{} holds a different run spec than the sweep file gives for this index; refusing to touch it",
                p.display()
            );
        }
        return Ok(());
    }
    std::fs::create_dir_all(&run.dir)
        .with_context(|| format!("cannot create {}", run.dir.display()))?;
    crate::store::files::write_atomic(&p, run.spec.to_yaml().as_bytes())
        .with_context(|| format!("cannot write {}", p.display()))
}

/// `runner sweep status` for a sweep folder: per-run state from the run folders, joined with
/// the scheduler's view of the runs' latest array tasks when Slurm submissions are recorded and
/// squeue answers. A task the scheduler no longer knows is shown as `gone` (it has ended).
pub fn status_table(sweep: &Sweep) -> String {
    let subs = match read_submissions(&sweep.out) {
        Ok(s) => s,
        Err(e) => {
            return format!(
                "{}note: {e:#}: showing the run folders only\n",
                super::sweep::status_table(sweep)
            )
        }
    };
    // Indices of submissions made for another version of the sweep file name other runs.
    let digest = Some(sweep_digest(sweep.text.as_bytes()));
    let all = subs.len();
    let subs: Vec<Submission> = subs
        .into_iter()
        .filter(|s| Some(&s.sweep_digest) == digest.as_ref())
        .collect();
    let older = if subs.len() < all {
        format!(
            "note: {} earlier submission(s) were made for another version of {} and are not shown\n",
            all - subs.len(),
            sweep.source.display()
        )
    } else {
        String::new()
    };
    if subs.is_empty() {
        return super::sweep::status_table(sweep) + &older;
    }
    let latest = latest_jobs(&subs);
    let view = query_scheduler(&unique_jobs(&subs));
    status_table_with(sweep, &latest, view.as_ref().map_err(|e| format!("{e:#}"))) + &older
}

/// [`status_table`] with the scheduler's answer given (for tests).
pub fn status_table_with(
    sweep: &Sweep,
    latest: &BTreeMap<usize, (String, usize)>,
    view: std::result::Result<&SchedulerView, String>,
) -> String {
    let row = |c: [&str; 9]| {
        format!(
            "{:>4}  {:<18} {:<22} {:>5}  {:<8} {:>14}  {:>8}  {:<12} {}\n",
            c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]
        )
    };
    let mut out = row([
        "#",
        "task",
        "variant",
        "seed",
        "state",
        "episode",
        "success",
        "task id",
        "scheduler",
    ]);
    let mut folder_counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut scheduler_counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut orphans = Vec::new();
    let mut held = Vec::new();
    for r in &sweep.runs {
        let s: Option<Status> = Sweep::run_state(r);
        let finished = Sweep::is_finished(r);
        let state = s
            .as_ref()
            .map(|s| format!("{:?}", s.state).to_lowercase())
            .unwrap_or_else(|| "new".into());
        *folder_counts.entry(state.clone()).or_insert(0) += 1;
        let job = latest.get(&r.index);
        let (task_id, sched, active) = match (job, &view) {
            (None, _) => ("-".to_string(), "-".to_string(), false),
            (Some((j, t)), Err(_)) => (format!("{j}_{t}"), "?".to_string(), true),
            (Some((j, t)), Ok(v)) => {
                let task = v.get(&(j.clone(), *t));
                if let Some(view) = task.filter(|x| x.is_held()) {
                    held.push(format!(
                        "#{} held: task {j}_{t} is {}: `scontrol release {j}_{t}` lets it run \
                         (or `scancel {j}_{t}`, then submit again)",
                        r.index,
                        view.describe()
                    ));
                }
                (
                    format!("{j}_{t}"),
                    task.map_or_else(|| "gone".to_string(), TaskView::describe),
                    task.is_some_and(TaskView::is_active),
                )
            }
        };
        if job.is_some() {
            let key = if sched.starts_with("HELD") {
                "held".to_string()
            } else {
                sched.split(' ').next().unwrap_or_default().to_lowercase()
            };
            *scheduler_counts.entry(key).or_insert(0) += 1;
        }
        // A run whose lock a live process holds is being trained (perhaps by a task the
        // ledger does not know).
        let held = super::sweep::lock_holder(r).is_some_and(|(_, gone)| gone.is_none());
        if !finished && !active && !held {
            orphans.push(r.index);
        }
        let episode = format!(
            "{}/{}",
            s.as_ref().map_or(0, |s| s.episode),
            r.spec.episodes
        );
        let success = s
            .as_ref()
            .map(|s| format!("{:.0}%", 100.0 * s.recent_success))
            .unwrap_or_else(|| "-".into());
        out.push_str(&row([
            &r.index.to_string(),
            &r.spec.task,
            &r.spec.variant,
            &r.spec.seed.to_string(),
            &state,
            &episode,
            &success,
            &task_id,
            &sched,
        ]));
    }
    let summary = |m: &BTreeMap<String, usize>| {
        m.iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    out.push_str(&format!(
        "{} runs: {}\n",
        sweep.runs.len(),
        summary(&folder_counts)
    ));
    match &view {
        Ok(_) => out.push_str(&format!(
            "scheduler: {}\n",
            if scheduler_counts.is_empty() {
                "no tasks".to_string()
            } else {
                summary(&scheduler_counts)
            }
        )),
        Err(e) => out.push_str(&format!(
            "scheduler not reachable ({e}): states are from the run folders only\n"
        )),
    }
    if view.is_ok() && !orphans.is_empty() {
        out.push_str(&format!(
            "{} unfinished run(s) without a queued or running task ({}): submit the sweep again \
             (`runner sweep <file> --backend slurm`) to run them\n",
            orphans.len(),
            array_spec(&orphans, None)
        ));
    }
    for h in held {
        out.push_str(&h);
        out.push('\n');
    }
    out + &super::sweep::run_notes(sweep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_spec_compresses_ranges_and_adds_the_limit() {
        assert_eq!(array_spec(&[0, 3, 5, 6, 7], Some(4)), "0,3,5-7%4");
        assert_eq!(array_spec(&[7, 5, 6, 5], None), "5-7");
        assert_eq!(array_spec(&[2], None), "2");
        assert_eq!(array_spec(&[0, 1, 3, 4, 9], Some(1)), "0-1,3-4,9%1");
    }

    #[test]
    fn slurm_time_formats() {
        assert_eq!(parse_time("30"), Ok(Some(1800)));
        assert_eq!(parse_time("10:30"), Ok(Some(630)));
        assert_eq!(parse_time("2:00:05"), Ok(Some(7205)));
        assert_eq!(parse_time("1-2"), Ok(Some(93600)));
        assert_eq!(parse_time("1-2:30"), Ok(Some(95400)));
        assert_eq!(parse_time("1-00:00:10"), Ok(Some(86410)));
        assert_eq!(parse_time("UNLIMITED"), Ok(None));
        for bad in ["", "1h", "1:2:3:4", "-5", "1-", "a:b", "0", "1-2:3:4:5"] {
            let e = parse_time(bad).unwrap_err();
            assert!(e.contains(&format!("'{bad}'")), "{bad}: {e}");
        }
    }

    #[test]
    fn memory_sizes() {
        assert_eq!(parse_mem("4G"), Ok(4096));
        assert_eq!(parse_mem("512"), Ok(512));
        assert_eq!(parse_mem("1536K"), Ok(2));
        assert!(parse_mem("4GB").unwrap_err().contains("'4GB'"));
        assert!(parse_mem("0").is_err());
    }

    fn opts() -> SlurmOptions {
        SlurmOptions::new(PathBuf::from("/opt/panda rl/runner"))
    }

    #[test]
    fn options_are_checked_and_errors_name_the_option() {
        opts().validate().unwrap();
        let err = |o: SlurmOptions| o.validate().unwrap_err().to_string();
        let mut o = opts();
        o.time = Some("4".into());
        assert!(
            err(o.clone()).starts_with("--warn-seconds: the warning 300 s"),
            "{}",
            err(o)
        );
        o.warn_seconds = 60;
        o.validate().unwrap();
        o.time = Some("4 hours".into());
        assert!(err(o).starts_with("--time: '4 hours' is not a Slurm time limit"));
        let mut o = opts();
        o.partition = Some("gpu; rm".into());
        assert!(err(o).starts_with("--partition: 'gpu; rm'"));
        let mut o = opts();
        o.cpus_per_task = 0;
        assert_eq!(err(o), "--cpus-per-task: must be at least 1");
        let mut o = opts();
        o.array_limit = Some(0);
        assert_eq!(err(o), "--array-limit: must be at least 1");
        let mut o = opts();
        o.warn_seconds = 70000;
        assert!(err(o).starts_with("--warn-seconds: must be between 1 and 65535"));
        let mut o = opts();
        o.mem = Some("lots".into());
        assert!(err(o).starts_with("--mem: 'lots'"));
        let mut o = opts();
        o.runner = PathBuf::from("runner");
        assert!(err(o).contains("must be an absolute path"));
        let mut o = opts();
        o.job_name = Some("my sweep".into());
        assert!(err(o).starts_with("--job-name: 'my sweep'"));
    }

    #[test]
    fn extra_lines_are_normalised_and_managed_options_refused() {
        assert_eq!(sbatch_line("--account=rl").unwrap(), "#SBATCH --account=rl");
        assert_eq!(
            sbatch_line("#SBATCH   --qos=short").unwrap(),
            "#SBATCH --qos=short"
        );
        assert_eq!(sbatch_line("-A rl").unwrap(), "#SBATCH -A rl");
        for (line, why) in [
            ("--array=0-3", "--array-limit"),
            ("-o x.out", "logs"),
            ("--time=10", "use --time"),
            ("#SBATCH -p gpu", "use --partition"),
            ("--no-requeue", "requeueable"),
            ("--signal=USR2@60", "--warn-seconds"),
        ] {
            let e = sbatch_line(line).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!(
                    "--sbatch-line '{line}': runner sets this option itself"
                )) && e.contains(why),
                "{line}: {e}"
            );
        }
        assert!(sbatch_line("account=rl").is_err());
        assert!(sbatch_line("--a=1\n--b=2").is_err());
    }

    #[test]
    fn script_holds_the_array_logs_signal_and_requeue() {
        let mut o = opts();
        o.time = Some("02:00:00".into());
        o.partition = Some("short".into());
        o.mem = Some("2G".into());
        o.cpus_per_task = 2;
        o.array_limit = Some(3);
        o.sbatch_lines = vec!["--account=rl".into()];
        let out = PathBuf::from("/data/runs/abl");
        let s = render_script(&ScriptPlan {
            sweep_name: "ablation v2",
            out: &out,
            indices: &[0, 3, 5, 6, 7],
            offset: 0,
            digest: "00ff00ff00ff00ff",
            opts: &o,
        });
        let sbatch: Vec<&str> = s.lines().filter(|l| l.starts_with("#SBATCH")).collect();
        assert_eq!(
            sbatch,
            [
                "#SBATCH --job-name=ablation_v2",
                "#SBATCH --array=0,3,5-7%3",
                "#SBATCH --output=/data/runs/abl/slurm/logs/%x_%A_%a.out",
                "#SBATCH --open-mode=append",
                "#SBATCH --ntasks=1",
                "#SBATCH --cpus-per-task=2",
                "#SBATCH --time=02:00:00",
                "#SBATCH --partition=short",
                "#SBATCH --mem=2G",
                "#SBATCH --signal=B:USR1@300",
                "#SBATCH --requeue",
                "#SBATCH --chdir=/data/runs/abl",
                "#SBATCH --account=rl",
            ]
        );
        assert!(s.contains("runner='/opt/panda rl/runner'\n"));
        assert!(s.contains(
            "\"$runner\" sweep-task \"$sweep\" --index \"$SLURM_ARRAY_TASK_ID\" --digest 00ff00ff00ff00ff &"
        ));
        assert!(s.contains("sweep='/data/runs/abl/sweep.yaml'\n"));
        assert!(s.contains("scontrol requeue \"$task\""));
        assert!(s.contains("for sweep \"ablation v2\" in /data/runs/abl.\n"));

        // A sweep name cannot add lines to the script.
        let s = render_script(&ScriptPlan {
            sweep_name: "x\nrm -rf /",
            out: &out,
            indices: &[0],
            offset: 0,
            digest: "00ff00ff00ff00ff",
            opts: &opts(),
        });
        let head: Vec<&str> = s.lines().take_while(|l| *l != "set -u").collect();
        assert!(
            head.iter().all(|l| l.is_empty() || l.starts_with('#')),
            "{s}"
        );
        assert!(s.contains("#SBATCH --job-name=x_rm_-rf__\n"));
    }

    #[test]
    fn squeue_lines_become_task_views() {
        let v = parse_squeue(
            "12|0|RUNNING|None\n12|3|PENDING|BeginTime\n13|N/A|RUNNING|None\n12|4|COMPLETED|None\n",
        );
        assert_eq!(v.len(), 3);
        let t = &v[&("12".to_string(), 3)];
        assert!(t.is_active());
        assert_eq!(t.describe(), "PENDING (BeginTime)");
        assert!(!v[&("12".to_string(), 4)].is_active());
        assert_eq!(v[&("12".to_string(), 0)].describe(), "RUNNING");
    }

    #[test]
    fn latest_submission_wins_per_index() {
        let sub = |job: &str, indices: Vec<usize>| Submission {
            job_id: job.into(),
            indices,
            sweep_digest: "d".into(),
            submitted: 0,
            token: String::new(),
            offset: 0,
        };
        let subs = vec![sub("5", vec![0, 1, 2]), sub("9", vec![2])];
        let m = latest_jobs(&subs);
        assert_eq!(m[&0], ("5".to_string(), 0));
        assert_eq!(m[&2], ("9".to_string(), 2));
        assert_eq!(unique_jobs(&subs), vec!["5".to_string(), "9".to_string()]);
    }

    #[test]
    fn status_joins_run_folders_with_the_scheduler() {
        let text = "name: s\nout: /nonexistent/panda-rl-status\ntasks: [point_reach]\n\
                    variants: {r: {algorithm: random}}\nseeds: 3\nepisodes: 5\n";
        let sweep = Sweep::parse(text, "s.yaml", Path::new("s.yaml"), None).unwrap();
        let latest: BTreeMap<usize, (String, usize)> =
            [(0, ("5".to_string(), 0)), (1, ("5".to_string(), 1))].into();
        let view = parse_squeue("5|0|PENDING|Priority\n");
        let table = status_table_with(&sweep, &latest, Ok(&view));
        let rows: Vec<&str> = table.lines().collect();
        assert!(
            rows[1].contains("new")
                && rows[1].contains("5_0")
                && rows[1].ends_with("PENDING (Priority)")
        );
        // A task the controller no longer knows has ended: it is gone.
        assert!(
            rows[2].contains("5_1") && rows[2].ends_with(" gone"),
            "{}",
            rows[2]
        );
        assert!(
            rows[3].split_whitespace().rev().take(2).all(|c| c == "-"),
            "{}",
            rows[3]
        );
        assert_eq!(rows[4], "3 runs: 3 new");
        assert_eq!(rows[5], "scheduler: 1 gone, 1 pending");
        assert!(
            rows[6].starts_with("2 unfinished run(s) without a queued or running task (1-2)"),
            "{}",
            rows[6]
        );

        let table = status_table_with(&sweep, &latest, Err("squeue not found".into()));
        assert!(
            table.lines().nth(1).unwrap().ends_with("5_0          ?"),
            "{table}"
        );
        assert!(table.contains("scheduler not reachable (squeue not found)"));
        assert!(!table.contains("without a queued"));
    }

    #[test]
    fn sbatch_paths_refuse_unquotable_characters() {
        check_sbatch_path(Path::new("/data/runs/a-b_c.1")).unwrap();
        for p in ["/data/my runs", "/data/100%", "/data/it's"] {
            assert!(check_sbatch_path(Path::new(p))
                .unwrap_err()
                .to_string()
                .contains("an #SBATCH line cannot carry"));
        }
    }

    #[test]
    fn short_bundled_and_abbreviated_managed_options_are_refused() {
        for line in [
            "-t60",
            "-o/x",
            "-a0-3",
            "-Jx",
            "-vt60",
            "-Hp gpu",
            "--tim=10",
            "--out=/x",
            "--account=rl --time=5",
            "#SBATCH -A rl -c4",
            "--comment=mine",
        ] {
            let e = sbatch_line(line).unwrap_err().to_string();
            assert!(e.contains("runner sets this option itself"), "{line}: {e}");
        }
        for line in [
            "-Arl",
            "-A rl",
            "--acc=rl",
            "--mem-per-cpu=2G",
            "--time-min=10",
            "-H",
            "--qos=x",
        ] {
            assert!(sbatch_line(line).is_ok(), "{line}");
        }
    }

    #[test]
    fn grids_beyond_max_array_size_are_split_with_offsets() {
        assert_eq!(
            split_arrays(&[0, 1, 2, 3], 1001),
            vec![(0, vec![0, 1, 2, 3])]
        );
        assert_eq!(
            split_arrays(&[5, 0, 1, 2, 3, 4, 9], 3),
            vec![(0, vec![0, 1, 2]), (3, vec![3, 4, 5]), (9, vec![9])]
        );
        assert_eq!(
            split_arrays(&[1500, 2], 1001),
            vec![(0, vec![2]), (1001, vec![1500])]
        );
        let cfg = "Configuration data as of 2026-01-01T00:00:00\nMaxArraySize            = 1001\nMaxJobCount = 10000\n";
        assert_eq!(parse_max_array_size(cfg), Some(1001));
        assert_eq!(parse_max_array_size("MaxJobCount = 3\n"), None);
        let s = render_script(&ScriptPlan {
            sweep_name: "s",
            out: Path::new("/data/s"),
            indices: &[1001, 1002, 1005],
            offset: 1001,
            digest: "00ff00ff00ff00ff",
            opts: &opts(),
        });
        assert!(s.contains("#SBATCH --array=0-1,4\n"), "{s}");
        assert!(
            s.contains("--index \"$((SLURM_ARRAY_TASK_ID + 1001))\" --digest"),
            "{s}"
        );
        let sub = Submission {
            job_id: "7".into(),
            indices: vec![1001, 1005],
            sweep_digest: "d".into(),
            submitted: 0,
            token: "t".into(),
            offset: 1001,
        };
        assert_eq!(latest_jobs(&[sub])[&1005], ("7".to_string(), 4));
    }

    #[test]
    fn held_tasks_are_shown_with_the_release_command_and_count_as_queued() {
        let v = parse_squeue(
            "5|0|PENDING|JobHeldAdmin\n5|1|REQUEUE_HOLD|None\n5|2|SPECIAL_EXIT|None\n5|3|PENDING|Priority\n",
        );
        for i in 0..3 {
            let t = &v[&("5".to_string(), i)];
            assert!(t.is_held() && t.is_active(), "{t:?}");
        }
        assert!(!v[&("5".to_string(), 3)].is_held());
        assert_eq!(v[&("5".to_string(), 0)].describe(), "HELD (JobHeldAdmin)");
        assert_eq!(v[&("5".to_string(), 2)].describe(), "HELD (SPECIAL_EXIT)");
        let text = "name: s\nout: /nonexistent/panda-rl-held\ntasks: [point_reach]\n\
                    variants: {r: {algorithm: random}}\nseeds: 4\nepisodes: 5\n";
        let sweep = Sweep::parse(text, "s.yaml", Path::new("s.yaml"), None).unwrap();
        let latest: BTreeMap<usize, (String, usize)> =
            (0..4).map(|i| (i, ("5".to_string(), i))).collect();
        let table = status_table_with(&sweep, &latest, Ok(&v));
        assert!(table.contains("scheduler: 3 held, 1 pending"), "{table}");
        assert!(
            table.contains(
                "#1 held: task 5_1 is HELD (REQUEUE_HOLD): `scontrol release 5_1` lets it run"
            ),
            "{table}"
        );
        assert!(!table.contains("without a queued"), "{table}");
    }
}
