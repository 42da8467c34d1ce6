//! `runner sweep status`: per-run state from the run folders, for any backend. A backend that
//! queues runs with a scheduler (Slurm) hands in a [`Queue`], its word on each run's latest
//! task, and the table gains its task id and scheduler columns.

use super::remaining::{remaining_of, RunProgress};
use super::sweep::{GridRun, Sweep};
use crate::store::lock::{self, LockInfo};
use crate::store::run_folder::{RunDir, RunState, Status};
use std::collections::{BTreeMap, BTreeSet};

/// A scheduler's word on one run's latest task.
#[derive(Debug, Clone, PartialEq)]
pub struct QueuedTask {
    /// The task's id, e.g. `5_0`.
    pub id: String,
    /// What the scheduler shows (`?` when it cannot be asked, `gone` when it forgot the task).
    pub state: String,
    /// The count the task adds to in the `scheduler:` line (`pending`, `held`, `gone`, ...).
    pub bucket: String,
    /// Queued, running or held: the run is not waiting for a new submission.
    pub active: bool,
    /// A line for under the table (how to release a held task).
    pub note: Option<String>,
}

/// What a scheduler says about a sweep's runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Queue {
    /// The latest task of each submitted run, by grid index.
    pub tasks: BTreeMap<usize, QueuedTask>,
    /// Why the scheduler could not be asked, if it could not.
    pub unreachable: Option<String>,
    /// The command that submits runs without a task again, for the hint under the table.
    pub resubmit: String,
}

/// Indices as ranges: `0,3,5-7`.
pub fn index_ranges(indices: &[usize]) -> String {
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
    parts.join(",")
}

/// What `runner sweep status` prints: the run folders' table, or with `queue` the table joined
/// with the scheduler's view of each run's latest task.
pub fn status_table(sweep: &Sweep, queue: Option<&Queue>) -> String {
    match queue {
        None => folder_table(sweep),
        Some(q) => queue_table(sweep, q),
    }
}

/// A run's state as the table shows it (`new` without a status).
fn state_name(s: &Option<Status>) -> String {
    s.as_ref()
        .map(|s| format!("{:?}", s.state).to_lowercase())
        .unwrap_or_else(|| "new".into())
}

/// "n runs: 2 done, 1 new" and the like.
fn summary(m: &BTreeMap<String, usize>) -> String {
    m.iter()
        .map(|(k, v)| format!("{v} {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// "; CPU 1.25 h (3 runs)": the CPU seconds the runs' status files record, summed (empty if
/// none records it).
fn cpu_total(recorded: &[f64]) -> String {
    if recorded.is_empty() {
        return String::new();
    }
    let hours = recorded.iter().sum::<f64>() / 3600.0;
    format!("; CPU {hours:.2} h ({} runs)", recorded.len())
}

/// Per-run state from the run folders only.
fn folder_table(sweep: &Sweep) -> String {
    let mut out = format!(
        "{:>4}  {:<18} {:<22} {:>5}  {:<8} {:>14}  {:>8}  {:>8}  {:>13}\n",
        "#", "task", "variant", "seed", "state", "episode", "success", "loss/low", "reset retries"
    );
    let mut counts = BTreeMap::new();
    let mut cpu = Vec::new();
    let mut progress = Vec::new();
    for r in &sweep.runs {
        let s = Sweep::run_state(r);
        cpu.extend(s.as_ref().and_then(|s| s.cpu_seconds));
        progress.push(RunProgress::of(r, s.as_ref()));
        let state = state_name(&s);
        *counts.entry(state.clone()).or_insert(0usize) += 1;
        out.push_str(&format!(
            "{:>4}  {:<18} {:<22} {:>5}  {:<8} {:>14}  {:>8}  {:>8}  {:>13}\n",
            r.index,
            r.spec.task,
            r.spec.variant,
            r.spec.seed,
            state,
            format!(
                "{}/{}",
                s.as_ref().map_or(0, |s| s.episode),
                r.spec.episodes
            ),
            s.as_ref()
                .map(|s| format!("{:.0}%", 100.0 * s.recent_success))
                .unwrap_or_else(|| "-".into()),
            loss_ratio(&s),
            s.as_ref()
                .map_or_else(|| "-".into(), |s| s.reset_retries.to_string())
        ));
    }
    out.push_str(&format!(
        "{} runs: {}{}\n",
        sweep.runs.len(),
        summary(&counts),
        cpu_total(&cpu)
    ));
    out.push_str(&remaining_of(&progress, |_| false).status_line());
    out + &run_notes(sweep)
}

/// Per-run state joined with the scheduler's view of each run's latest task. The columns
/// differ from [`folder_table`]'s: task id and scheduler instead of reset retries.
fn queue_table(sweep: &Sweep, queue: &Queue) -> String {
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
    let mut notes = Vec::new();
    let mut cpu = Vec::new();
    let mut progress = Vec::new();
    for r in &sweep.runs {
        let s = Sweep::run_state(r);
        cpu.extend(s.as_ref().and_then(|s| s.cpu_seconds));
        let finished = Sweep::finished_by(r, s.as_ref());
        progress.push(RunProgress::of(r, s.as_ref()));
        let state = state_name(&s);
        *folder_counts.entry(state.clone()).or_insert(0) += 1;
        let task = queue.tasks.get(&r.index);
        if let Some(t) = task {
            notes.extend(t.note.clone());
            *scheduler_counts.entry(t.bucket.clone()).or_insert(0) += 1;
        }
        let active = task.is_some_and(|t| t.active);
        // A run whose lock a live process holds is being trained (perhaps by a task the
        // scheduler's records do not name).
        let held = lock_holder(r).is_some_and(|(_, gone)| gone.is_none());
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
            task.map_or("-", |t| &t.id),
            task.map_or("-", |t| &t.state),
        ]));
    }
    out.push_str(&format!(
        "{} runs: {}{}\n",
        sweep.runs.len(),
        summary(&folder_counts),
        cpu_total(&cpu)
    ));
    match &queue.unreachable {
        None => out.push_str(&format!(
            "scheduler: {}\n",
            if scheduler_counts.is_empty() {
                "no tasks".to_string()
            } else {
                summary(&scheduler_counts)
            }
        )),
        Some(e) => out.push_str(&format!(
            "scheduler not reachable ({e}): states are from the run folders only\n"
        )),
    }
    if queue.unreachable.is_none() && !orphans.is_empty() {
        out.push_str(&format!(
            "{} unfinished run(s) without a queued or running task ({}): submit the sweep again \
             ({}) to run them\n",
            orphans.len(),
            index_ranges(&orphans),
            queue.resubmit
        ));
    }
    out.push_str(&remaining_of(&progress, |_| false).status_line());
    for n in notes {
        out.push_str(&n);
        out.push('\n');
    }
    out + &run_notes(sweep)
}

/// The holder of a run's `train.lock`, if any, and why it is gone if it provably is.
pub fn lock_holder(r: &GridRun) -> Option<(LockInfo, Option<String>)> {
    let info = lock::read(&RunDir::new(&r.dir).lock(), 0).ok()??;
    let gone = lock::gone(&info, lock::Timing::from_env());
    Some((info, gone))
}

/// The last loss block over the lowest (`x1.3`, a `!` once the collapse warning is raised).
fn loss_ratio(s: &Option<Status>) -> String {
    let Some(s) = s else { return "-".into() };
    let mark = if s.collapse_warning.is_some() {
        "!"
    } else {
        ""
    };
    s.loss_ratio
        .map_or_else(|| "-".into(), |r| format!("x{r:.1}{mark}"))
}

/// Lines for `sweep status`: who holds each locked run, each failed run's reason, and each
/// collapse warning.
pub fn run_notes(sweep: &Sweep) -> String {
    let mut out = String::new();
    for r in &sweep.runs {
        if let Some((info, gone)) = lock_holder(r) {
            out.push_str(&format!(
                "#{} busy: held by {}, heartbeat {} s ago{}\n",
                r.index,
                info.describe(),
                info.age(),
                gone.map(|g| format!(
                    " (its holder is gone: {g}; the next trainer breaks the lock)"
                ))
                .unwrap_or_default()
            ));
        }
        if let Some(w) = Sweep::run_state(r).and_then(|s| s.collapse_warning) {
            out.push_str(&format!(
                "#{} {} {} seed {}: {}\n",
                r.index,
                r.spec.task,
                r.spec.variant,
                r.spec.seed,
                super::collapse::describe(&w)
            ));
        }
        if let Some(s) = Sweep::run_state(r).filter(|s| s.state == RunState::Failed) {
            out.push_str(&format!(
                "#{} failed: {}\n",
                r.index,
                s.reason.as_deref().unwrap_or("no reason recorded")
            ));
        }
    }
    out
}
