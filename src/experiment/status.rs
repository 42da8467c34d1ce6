//! `runner sweep status`: per-run state from the run folders, for any backend. A backend that
//! queues runs with a scheduler (Slurm) hands in a [`Queue`], its word on each run's latest
//! task, and the table gains its task id and scheduler columns.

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

/// One run as the remaining-time estimate sees it.
#[derive(Debug, Clone, PartialEq)]
struct RunProgress {
    task: String,
    variant: String,
    episodes: u64,
    finished: bool,
    /// Episodes trained and the wall seconds they took (0 and 0 for a new run).
    episode: u64,
    wall_seconds: f64,
}

fn progress_of(sweep: &Sweep) -> Vec<RunProgress> {
    sweep
        .runs
        .iter()
        .map(|r| {
            let s = Sweep::run_state(r);
            RunProgress {
                task: r.spec.task.clone(),
                variant: r.spec.variant.clone(),
                episodes: r.spec.episodes,
                finished: Sweep::is_finished(r),
                episode: s.as_ref().map_or(0, |s| s.episode),
                wall_seconds: s.as_ref().map_or(0.0, |s| s.wall_seconds),
            }
        })
        .collect()
}

/// Mean wall seconds per episode of the finished runs that `keep` selects.
fn seconds_per_episode(runs: &[RunProgress], keep: impl Fn(&RunProgress) -> bool) -> Option<f64> {
    let rates: Vec<f64> = runs
        .iter()
        .filter(|r| r.finished && r.episode > 0 && keep(r))
        .map(|r| r.wall_seconds / r.episode as f64)
        .collect();
    (!rates.is_empty()).then(|| rates.iter().sum::<f64>() / rates.len() as f64)
}

/// The unfinished runs' estimated remaining wall time (see [`remaining`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Remaining {
    /// Wall seconds, summed over the estimated runs.
    pub run_seconds: f64,
    /// Runs estimated from finished runs of their task and variant, from their variant's
    /// finished runs on other tasks, and from their own episodes so far.
    pub by: [usize; 3],
    /// Unfinished runs without an estimate (nothing of their variant has trained).
    pub unknown: usize,
}

impl Remaining {
    pub fn estimated(&self) -> usize {
        self.by.iter().sum()
    }

    /// Wall hours at `jobs` runs at a time (the estimated runs shared among at most `jobs`).
    pub fn hours_at(&self, jobs: usize) -> f64 {
        self.run_seconds / 3600.0 / jobs.clamp(1, self.estimated().max(1)) as f64
    }

    /// For the detached sweep's progress line: the hours left at `jobs` runs at a time (empty
    /// when no unfinished run has an estimate).
    pub fn log_suffix(&self, jobs: usize) -> String {
        if self.estimated() == 0 {
            return String::new();
        }
        let jobs = jobs.max(1);
        format!(
            "; about {:.1} h left at {jobs} at a time ({:.1} run-hours for {} runs, from \
             finished runs' time per episode; `runner sweep status` says how)",
            self.hours_at(jobs),
            self.run_seconds / 3600.0,
            self.estimated()
        )
    }
}

/// The unfinished runs' remaining episodes timed at the wall seconds per episode of finished
/// runs of the same task and variant, else of the variant on other tasks, else of the run's own
/// episodes so far.
pub fn remaining(sweep: &Sweep) -> Remaining {
    remaining_of(&progress_of(sweep))
}

fn remaining_of(runs: &[RunProgress]) -> Remaining {
    let mut out = Remaining {
        run_seconds: 0.0,
        by: [0; 3],
        unknown: 0,
    };
    for r in runs.iter().filter(|r| !r.finished) {
        let same = |o: &RunProgress| o.task == r.task && o.variant == r.variant;
        let rates = [
            seconds_per_episode(runs, same),
            seconds_per_episode(runs, |o| o.variant == r.variant),
            (r.episode > 0).then(|| r.wall_seconds / r.episode as f64),
        ];
        match rates.iter().position(Option::is_some) {
            Some(i) => {
                out.by[i] += 1;
                let left = r.episodes.saturating_sub(r.episode) as f64;
                out.run_seconds += rates[i].unwrap_or(0.0) * left;
            }
            None => out.unknown += 1,
        }
    }
    out
}

/// [`remaining`] as a line for under the table (empty when every run has finished).
fn remaining_line(runs: &[RunProgress]) -> String {
    let r = remaining_of(runs);
    let timed = r.estimated();
    if timed + r.unknown == 0 {
        return String::new();
    }
    let sources: Vec<String> = [
        "finished runs of their task and variant",
        "their variant's finished runs on other tasks",
        "their own episodes so far",
    ]
    .iter()
    .zip(r.by)
    .filter(|(_, n)| *n > 0)
    .map(|(what, n)| format!("{n} by {what}"))
    .collect();
    let mut line = if timed > 0 {
        format!(
            "remaining: about {:.1} run-hours of wall time for {timed} run(s) ({}); divide by the \
             runs at a time for hours",
            r.run_seconds / 3600.0,
            sources.join(", ")
        )
    } else {
        "remaining: no estimate yet".to_string()
    };
    if r.unknown > 0 {
        line.push_str(&format!(
            "; {} run(s) not estimated (nothing of their variant has trained yet)",
            r.unknown
        ));
    }
    line + "\n"
}

/// Per-run state from the run folders only.
fn folder_table(sweep: &Sweep) -> String {
    let mut out = format!(
        "{:>4}  {:<18} {:<22} {:>5}  {:<8} {:>14}  {:>8}  {:>8}  {:>13}\n",
        "#", "task", "variant", "seed", "state", "episode", "success", "loss/low", "reset retries"
    );
    let mut counts = BTreeMap::new();
    let mut cpu = Vec::new();
    for r in &sweep.runs {
        let s = Sweep::run_state(r);
        cpu.extend(s.as_ref().and_then(|s| s.cpu_seconds));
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
    out.push_str(&remaining_line(&progress_of(sweep)));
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
    for r in &sweep.runs {
        let s = Sweep::run_state(r);
        cpu.extend(s.as_ref().and_then(|s| s.cpu_seconds));
        let finished = Sweep::is_finished(r);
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
    out.push_str(&remaining_line(&progress_of(sweep)));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn run(task: &str, variant: &str, finished: bool, episode: u64, wall: f64) -> RunProgress {
        RunProgress {
            task: task.into(),
            variant: variant.into(),
            episodes: 100,
            finished,
            episode,
            wall_seconds: wall,
        }
    }

    #[test]
    fn remaining_time_comes_from_the_closest_finished_runs() {
        let runs = vec![
            // Finished: a/x at 2 and 4 s an episode (mean 3), b/x at 10, a/y at 1.
            run("a", "x", true, 100, 200.0),
            run("a", "x", true, 100, 400.0),
            run("b", "x", true, 100, 1000.0),
            run("a", "y", true, 100, 100.0),
            // Unfinished: a/x half done (50 x 3 s), c/x new (by x's mean over tasks:
            // (2 + 4 + 10) / 3 s, 100 episodes), b/z by its own rate (5 s, 60 left), d/w new.
            run("a", "x", false, 50, 99.0),
            run("c", "x", false, 0, 0.0),
            run("b", "z", false, 40, 200.0),
            run("d", "w", false, 0, 0.0),
        ];
        let want: f64 = (50.0 * 3.0 + 100.0 * 16.0 / 3.0 + 60.0 * 5.0) / 3600.0;
        assert_eq!(
            remaining_line(&runs),
            format!(
                "remaining: about {want:.1} run-hours of wall time for 3 run(s) (1 by finished \
                 runs of their task and variant, 1 by their variant's finished runs on other \
                 tasks, 1 by their own episodes so far); divide by the runs at a time for hours; \
                 1 run(s) not estimated (nothing of their variant has trained yet)\n"
            )
        );
        assert!((want - 0.2731).abs() < 1e-4, "{want}");
    }

    #[test]
    fn hours_share_the_estimated_runs_among_the_jobs() {
        let r = Remaining {
            run_seconds: 6.0 * 3600.0,
            by: [2, 1, 0],
            unknown: 4,
        };
        assert_eq!(
            (r.hours_at(2), r.hours_at(3), r.hours_at(8)),
            (3.0, 2.0, 2.0)
        );
        assert_eq!(r.hours_at(0), 6.0);
        assert_eq!(
            r.log_suffix(2),
            "; about 3.0 h left at 2 at a time (6.0 run-hours for 3 runs, from finished runs' \
             time per episode; `runner sweep status` says how)"
        );
        let none = Remaining {
            run_seconds: 0.0,
            by: [0; 3],
            unknown: 2,
        };
        assert_eq!(none.log_suffix(2), "");
    }

    #[test]
    fn no_line_once_every_run_has_finished_and_no_estimate_before_any_trains() {
        assert_eq!(remaining_line(&[run("a", "x", true, 100, 5.0)]), "");
        assert_eq!(
            remaining_line(&[run("a", "x", false, 0, 0.0)]),
            "remaining: no estimate yet; 1 run(s) not estimated (nothing of their variant has \
             trained yet)\n"
        );
    }
}
