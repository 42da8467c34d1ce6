//! The episodes to threshold as a time to event, per task and variant
//! ([`crate::experiment::survival`]): only finished runs count, as in the other tables.

use super::{RunData, Summary};
use crate::experiment::rliable::Interval;
use crate::experiment::survival::{self, Observation};
use std::collections::BTreeSet;

/// Kaplan-Meier statistics of the episodes to threshold of a task and variant's finished runs.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeToEvent {
    pub observations: Vec<Observation>,
    pub steps: Vec<survival::Step>,
    pub median: survival::Median,
    /// The restricted mean's horizon: the task's shortest budget of a finished run.
    pub tau: u64,
    /// Area under S up to tau, with a bootstrap interval (NaN without finished runs).
    pub restricted_mean: Interval,
    /// Restricted mean over the baseline's, and the log-rank test against the baseline (None
    /// for the baseline itself or without data on either side).
    pub ratio_to_baseline: Option<Interval>,
    pub log_rank: Option<survival::LogRank>,
}

impl TimeToEvent {
    /// The Kaplan-Meier estimate and median; the rest is filled in by [`time_to_event`].
    pub(super) fn of(observations: Vec<Observation>) -> TimeToEvent {
        let steps = survival::kaplan_meier(&observations);
        TimeToEvent {
            median: survival::median(&steps),
            steps,
            observations,
            tau: 0,
            restricted_mean: Interval {
                point: f64::NAN,
                lo: f64::NAN,
                hi: f64::NAN,
            },
            ratio_to_baseline: None,
            log_rank: None,
        }
    }
}

/// Per task: tau (the shortest budget of its finished runs), each variant's restricted mean
/// with its bootstrap interval, and against the baseline the ratio of restricted means and the
/// log-rank test. Returns the tasks whose finished runs have different budgets.
pub(super) fn time_to_event(
    summaries: &mut [Summary],
    runs: &[RunData],
    baseline: &str,
    resamples: usize,
    seed: u64,
) -> Vec<String> {
    let mut mixed = Vec::new();
    let tasks: Vec<String> = summaries.iter().map(|s| s.task.clone()).collect();
    for task in tasks.iter().collect::<BTreeSet<_>>() {
        let budgets: BTreeSet<u64> = runs
            .iter()
            .filter(|r| &r.task == task && r.finished())
            .map(|r| r.budget)
            .collect();
        let Some(&tau) = budgets.first() else {
            continue;
        };
        if budgets.len() > 1 {
            mixed.push(task.clone());
        }
        let base: Option<Vec<Observation>> = summaries
            .iter()
            .find(|s| &s.task == task && s.variant == baseline)
            .map(|s| s.time_to_event.observations.clone())
            .filter(|o| !o.is_empty());
        for s in summaries.iter_mut().filter(|s| &s.task == task) {
            let t = &mut s.time_to_event;
            t.tau = tau;
            if t.observations.is_empty() {
                continue;
            }
            let rng =
                |what: &str| crate::rng::stream(seed, &format!("{what}/{task}/{}", s.variant), 0);
            t.restricted_mean = survival::restricted_mean_interval(
                &t.observations,
                tau,
                resamples,
                &mut rng("restricted_mean"),
            );
            if let (Some(b), true) = (&base, s.variant != baseline) {
                t.ratio_to_baseline = Some(survival::restricted_mean_ratio(
                    &t.observations,
                    b,
                    tau,
                    resamples,
                    &mut rng("restricted_mean_ratio"),
                ));
                t.log_rank = survival::log_rank(&t.observations, b);
            }
        }
    }
    mixed
}
