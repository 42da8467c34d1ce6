//! The steps of [`build`](super::build): reading the runs, each (task, variant)'s curve and
//! summary, and the ratios to the baseline.

use super::{
    final_score, first_reach, largest_fall, read_run, CurvePoint, RunData, Summary, TimeToEvent,
};
use crate::experiment::stats::{mean_ci, Threshold};
use crate::experiment::survival::Observation;
use crate::experiment::sweep::Sweep;
use std::collections::BTreeMap;

/// Every run of the sweep, in grid order.
pub(super) fn read_runs(sweep: &Sweep) -> Vec<RunData> {
    let mut runs = Vec::new();
    for r in &sweep.runs {
        // A run that cannot be read is left out with its reason; the others are reported.
        let data = read_run(
            &r.dir,
            (&r.spec.task, &r.spec.variant, r.spec.seed),
            r.spec.episodes,
            r.spec.eval.episodes,
        )
        .unwrap_or_else(|e| RunData {
            task: r.spec.task.clone(),
            variant: r.spec.variant.clone(),
            seed: r.spec.seed,
            budget: r.spec.episodes,
            evals: Vec::new(),
            successes: Vec::new(),
            eval_episodes: r.spec.eval.episodes,
            episodes_done: 0,
            env_steps: 0,
            wall_seconds: 0.0,
            losses: Vec::new(),
            notes: vec![format!("{}: left out: {e:#}", r.dir.display())],
        });
        runs.push(data);
    }
    runs
}

/// The mean smoothed curve of a (task, variant)'s seeds, at every episode any of them evaluated.
pub(super) fn curve(seeds: &[&RunData], window: usize) -> Vec<CurvePoint> {
    let smoothed: Vec<BTreeMap<u64, f64>> = seeds
        .iter()
        .map(|r| r.smoothed(window).into_iter().collect())
        .collect();
    let grid: std::collections::BTreeSet<u64> =
        smoothed.iter().flat_map(|m| m.keys().copied()).collect();
    grid.iter()
        .map(|&episode| {
            let vals: Vec<f64> = smoothed
                .iter()
                .filter_map(|m| m.get(&episode).copied())
                .collect();
            CurvePoint {
                episode,
                ci: mean_ci(&vals),
            }
        })
        .collect()
}

/// A (task, variant)'s statistics over its finished seeds.
pub(super) fn summarise(
    task: &str,
    variant: &str,
    seeds: Vec<&RunData>,
    window: usize,
    exact: Threshold,
) -> Summary {
    let (seeds, unfinished): (Vec<&RunData>, Vec<&RunData>) =
        seeds.into_iter().partition(|r| r.finished());
    let finals: Vec<f64> = seeds.iter().map(|r| final_score(r, window)).collect();
    let smooth: Vec<Vec<(u64, u64, u64)>> = seeds.iter().map(|r| r.window_counts(window)).collect();
    let reach: Vec<(u64, bool)> = smooth
        .iter()
        .filter_map(|c| first_reach(c, exact))
        .collect();
    let to_threshold = mean_ci(&reach.iter().map(|r| r.0 as f64).collect::<Vec<_>>());
    let falls: Vec<f64> = smooth.iter().map(|c| largest_fall(c)).collect();
    let sps: Vec<f64> = seeds
        .iter()
        .filter(|r| r.wall_seconds > 0.0)
        .map(|r| r.env_steps as f64 / r.wall_seconds)
        .collect();
    let wall: Vec<f64> = seeds.iter().map(|r| r.wall_seconds).collect();
    Summary {
        task: task.to_string(),
        variant: variant.to_string(),
        seeds: seeds.len(),
        unfinished: unfinished.len(),
        final_success: mean_ci(&finals),
        to_threshold,
        reached: reach.iter().filter(|r| r.1).count(),
        fall: mean_ci(&falls),
        worst_fall: falls.iter().copied().fold(f64::NAN, f64::max),
        ratio_to_baseline: f64::NAN,
        steps_per_second: mean_ci(&sps).mean,
        wall_hours: mean_ci(&wall).mean / 3600.0,
        time_to_event: TimeToEvent::of(
            reach
                .iter()
                .map(|&(episode, reached)| Observation { episode, reached })
                .collect(),
        ),
    }
}

/// Each summary's episodes to threshold over its task's baseline's.
pub(super) fn set_ratios(summaries: &mut [Summary], baseline: &str) {
    let all_reached = |s: &Summary| s.seeds > 0 && s.reached == s.seeds;
    for i in 0..summaries.len() {
        let base = summaries
            .iter()
            .find(|s| s.task == summaries[i].task && s.variant == baseline)
            .filter(|s| all_reached(s))
            .map(|s| s.to_threshold.mean)
            .unwrap_or(f64::NAN);
        summaries[i].ratio_to_baseline = if all_reached(&summaries[i]) {
            summaries[i].to_threshold.mean / base
        } else {
            f64::NAN
        };
    }
}
