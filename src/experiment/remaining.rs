//! How long a sweep's unfinished runs have left, for `runner sweep status` and the detached
//! sweep's progress log: each run's remaining episodes at the wall seconds per episode of the
//! closest runs that tell. In order: the finished runs of its task and variant, its own
//! episodes so far (once it has [`OWN_RATE_AFTER`]), its variant's finished runs on other
//! tasks, its own episodes however few. The figures carry whatever contention those runs had.

use super::sweep::{GridRun, Sweep};
use crate::store::run_folder::Status;
use std::collections::HashMap;

/// Episodes of its own after which a run's rate is preferred to other tasks' runs.
pub const OWN_RATE_AFTER: u64 = 50;

/// One run as the estimate sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunProgress {
    /// The run's grid index.
    pub index: usize,
    pub task: String,
    pub variant: String,
    pub episodes: u64,
    /// Done with every episode ([`Sweep::finished_by`]).
    pub finished: bool,
    /// Episodes trained and the wall seconds they took (0 and 0 for a new run).
    pub episode: u64,
    pub wall_seconds: f64,
}

impl RunProgress {
    /// Run `r` as its status file `status` (already read) has it.
    pub fn of(r: &GridRun, status: Option<&Status>) -> RunProgress {
        RunProgress {
            index: r.index,
            task: r.spec.task.clone(),
            variant: r.spec.variant.clone(),
            episodes: r.spec.episodes,
            finished: Sweep::finished_by(r, status),
            episode: status.map_or(0, |s| s.episode),
            wall_seconds: status.map_or(0.0, |s| s.wall_seconds),
        }
    }
}

/// Every run of `sweep`, its status file read once.
pub fn progress_of(sweep: &Sweep) -> Vec<RunProgress> {
    sweep
        .runs
        .iter()
        .map(|r| RunProgress::of(r, Sweep::run_state(r).as_ref()))
        .collect()
}

/// The unfinished runs' estimated remaining wall time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Remaining {
    /// Wall seconds, summed over the estimated runs.
    pub run_seconds: f64,
    /// The longest single run's share of them.
    pub longest_seconds: f64,
    /// Runs estimated from finished runs of their task and variant, from their own episodes,
    /// and from their variant's finished runs on other tasks.
    pub by: [usize; 3],
    /// Unfinished runs without an estimate: no finished run of their variant, no episode yet.
    pub unknown: usize,
}

/// Sum and count of wall seconds per episode.
type Rates<K> = HashMap<K, (f64, usize)>;

fn mean(rates: Option<&(f64, usize)>) -> Option<f64> {
    rates.map(|&(sum, n)| sum / n as f64)
}

/// [`Remaining`] of the unfinished runs of `runs` that `skip` (by grid index) does not leave out.
pub fn remaining_of(runs: &[RunProgress], skip: impl Fn(usize) -> bool) -> Remaining {
    let mut by_task: Rates<(&str, &str)> = HashMap::new();
    let mut by_variant: Rates<&str> = HashMap::new();
    for r in runs
        .iter()
        .filter(|r| r.finished && r.episode > 0 && r.wall_seconds > 0.0)
    {
        let rate = r.wall_seconds / r.episode as f64;
        for e in [
            by_task.entry((&r.task, &r.variant)).or_default(),
            by_variant.entry(&r.variant).or_default(),
        ] {
            *e = (e.0 + rate, e.1 + 1);
        }
    }
    let mut out = Remaining {
        run_seconds: 0.0,
        longest_seconds: 0.0,
        by: [0; 3],
        unknown: 0,
    };
    for r in runs.iter().filter(|r| !r.finished && !skip(r.index)) {
        let left = r.episodes.saturating_sub(r.episode);
        if left == 0 {
            continue;
        }
        let own =
            (r.episode > 0 && r.wall_seconds > 0.0).then(|| r.wall_seconds / r.episode as f64);
        let rated = mean(by_task.get(&(r.task.as_str(), r.variant.as_str())))
            .map(|x| (0, x))
            .or(own.filter(|_| r.episode >= OWN_RATE_AFTER).map(|x| (1, x)))
            .or(mean(by_variant.get(r.variant.as_str())).map(|x| (2, x)))
            .or(own.map(|x| (1, x)));
        match rated {
            Some((source, rate)) => {
                out.by[source] += 1;
                let seconds = rate * left as f64;
                out.run_seconds += seconds;
                out.longest_seconds = out.longest_seconds.max(seconds);
            }
            None => out.unknown += 1,
        }
    }
    out
}

impl Remaining {
    pub fn estimated(&self) -> usize {
        self.by.iter().sum()
    }

    /// Wall hours at `jobs` runs at a time: the estimated runs shared among the jobs, and never
    /// less than the longest run alone.
    pub fn hours_at(&self, jobs: usize) -> f64 {
        let shared = self.run_seconds / jobs.clamp(1, self.estimated().max(1)) as f64;
        shared.max(self.longest_seconds) / 3600.0
    }

    fn not_estimated(&self) -> String {
        if self.unknown == 0 {
            return String::new();
        }
        format!(
            "; {} run(s) not estimated (no finished run of their variant, no episode of their \
             own yet)",
            self.unknown
        )
    }

    /// The line under `runner sweep status`'s table (empty when no unfinished run has
    /// episodes left).
    pub fn status_line(&self) -> String {
        let timed = self.estimated();
        if timed + self.unknown == 0 {
            return String::new();
        }
        if timed == 0 {
            return format!("remaining: no estimate yet{}\n", self.not_estimated());
        }
        let sources: Vec<String> = [
            "finished runs of their task and variant",
            "their own episodes so far",
            "their variant's finished runs on other tasks",
        ]
        .iter()
        .zip(self.by)
        .filter(|(_, n)| *n > 0)
        .map(|(what, n)| format!("{n} by {what}"))
        .collect();
        format!(
            "remaining: about {:.1} run-hours of wall time for {timed} run(s) ({}); divide by the \
             runs at a time for hours, at least the longest run's {:.1} h{}\n",
            self.run_seconds / 3600.0,
            sources.join(", "),
            self.longest_seconds / 3600.0,
            self.not_estimated()
        )
    }

    /// For the detached sweep's progress line (empty when no unfinished run has an estimate).
    pub fn log_suffix(&self, jobs: usize) -> String {
        if self.estimated() == 0 {
            return String::new();
        }
        let jobs = jobs.max(1);
        format!(
            "; about {:.1} h left at {jobs} at a time ({:.1} run-hours for {} run(s), from time \
             per episode so far; `runner sweep status` says how){}",
            self.hours_at(jobs),
            self.run_seconds / 3600.0,
            self.estimated(),
            self.not_estimated()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(task: &str, variant: &str, finished: bool, episode: u64, wall: f64) -> RunProgress {
        RunProgress {
            index: 0,
            task: task.into(),
            variant: variant.into(),
            episodes: 100,
            finished,
            episode,
            wall_seconds: wall,
        }
    }

    fn indexed(runs: Vec<RunProgress>) -> Vec<RunProgress> {
        runs.into_iter()
            .enumerate()
            .map(|(index, r)| RunProgress { index, ..r })
            .collect()
    }

    #[test]
    fn each_run_is_timed_by_the_closest_runs_that_tell() {
        let runs = indexed(vec![
            // Finished: a/x at 2 and 4 s an episode (mean 3), b/x at 10, a/y at 1; a finished
            // run with no recorded time tells nothing.
            run("a", "x", true, 100, 200.0),
            run("a", "x", true, 100, 400.0),
            run("b", "x", true, 100, 1000.0),
            run("a", "y", true, 100, 100.0),
            run("c", "x", true, 100, 0.0),
            // Unfinished, 4-10:
            run("a", "x", false, 50, 99.0), // its task and variant's 3 s: 150 s
            run("c", "x", false, 60, 60.0), // its own 1 s, 60 episodes in: 40 s
            run("c", "x", false, 10, 100.0), // x's 16/3 s over tasks, not its own 10: 480 s
            run("b", "z", false, 40, 200.0), // its own 5 s however few: 300 s
            run("d", "w", false, 0, 0.0),   // nothing to go by
            run("a", "y", false, 100, 90.0), // no episode left
            run("a", "y", false, 120, 90.0), // past its episodes
        ]);
        let r = remaining_of(&runs, |_| false);
        let want = 150.0 + 40.0 + 90.0 * 16.0 / 3.0 + 300.0;
        assert!((r.run_seconds - want).abs() < 1e-9, "{r:?}");
        assert_eq!((r.by, r.unknown, r.longest_seconds), ([1, 2, 1], 1, 480.0));
        assert_eq!(
            r.status_line(),
            "remaining: about 0.3 run-hours of wall time for 4 run(s) (1 by finished runs of \
             their task and variant, 2 by their own episodes so far, 1 by their variant's \
             finished runs on other tasks); divide by the runs at a time for hours, at least \
             the longest run's 0.1 h; 1 run(s) not estimated (no finished run of their variant, \
             no episode of their own yet)\n"
        );
        // Left out by index (the detached sweep leaves out the runs it has ended).
        let skipped = remaining_of(&runs, |i| i == 7 || i == 8);
        assert_eq!((skipped.by, skipped.run_seconds), ([1, 1, 0], 190.0));
    }

    #[test]
    fn hours_share_the_runs_among_the_jobs_but_not_below_the_longest() {
        let r = Remaining {
            run_seconds: 6.0 * 3600.0,
            longest_seconds: 2.5 * 3600.0,
            by: [2, 1, 0],
            unknown: 4,
        };
        assert_eq!(
            (r.hours_at(2), r.hours_at(3), r.hours_at(8)),
            (3.0, 2.5, 2.5)
        );
        assert_eq!(r.hours_at(0), 6.0);
        assert_eq!(
            r.log_suffix(2),
            "; about 3.0 h left at 2 at a time (6.0 run-hours for 3 run(s), from time per \
             episode so far; `runner sweep status` says how); 4 run(s) not estimated (no \
             finished run of their variant, no episode of their own yet)"
        );
        let none = Remaining {
            run_seconds: 0.0,
            longest_seconds: 0.0,
            by: [0; 3],
            unknown: 2,
        };
        assert_eq!(none.log_suffix(2), "");
    }

    #[test]
    fn no_line_once_every_run_has_finished_and_no_estimate_before_any_trains() {
        let line = |runs: Vec<RunProgress>| remaining_of(&runs, |_| false).status_line();
        assert_eq!(line(vec![run("a", "x", true, 100, 5.0)]), "");
        assert_eq!(
            line(vec![run("a", "x", false, 0, 0.0)]),
            "remaining: no estimate yet; 1 run(s) not estimated (no finished run of their \
             variant, no episode of their own yet)\n"
        );
    }
}
