//! `runner report <sweep folder>`: learning curves with intervals, tables and figures.
//!
//! Per task and variant: each seed's greedy-evaluation success rate is smoothed by a trailing
//! rolling mean, then seeds are aggregated on the common evaluation grid (mean and 95%
//! Student-t interval). Partial sweeps report what they have. Every threshold decision uses
//! the evaluations' integer success counts: a window reaches the threshold when its summed
//! successes are at least threshold x its summed episodes.

use super::rliable::{self, Interval};
use super::stats::{rolling_mean, MeanCi, Threshold};
use super::sweep::Sweep;
use crate::store::csv::read_csv_whole_rows;
use crate::store::run_folder::RunDir;
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

pub mod figure;
mod files;
mod summary;
mod time_to_event;
pub use files::write;
use summary::{curve, read_runs, set_ratios, summarise};
use time_to_event::time_to_event;
pub use time_to_event::TimeToEvent;

/// What one run has logged so far.
#[derive(Debug, Clone, PartialEq)]
pub struct RunData {
    pub task: String,
    pub variant: String,
    pub seed: u64,
    pub budget: u64,
    /// (episode, success rate) of each evaluation.
    pub evals: Vec<(u64, f64)>,
    /// Successes of each evaluation (as `evals`), out of `eval_episodes` episodes each.
    pub successes: Vec<u64>,
    pub eval_episodes: u64,
    pub episodes_done: u64,
    pub env_steps: u64,
    pub wall_seconds: f64,
    /// (episode, mean training loss) of each train.csv row that has one (learners that update
    /// after every episode: the TD or critic loss of that episode's updates).
    pub losses: Vec<(u64, f64)>,
    /// What the report had to leave out of this run (torn rows, unreadable files).
    pub notes: Vec<String>,
}

impl RunData {
    /// Trained its whole budget and has evaluations: the runs the tables and scores count.
    pub fn finished(&self) -> bool {
        !self.evals.is_empty() && self.episodes_done >= self.budget
    }

    /// (episode, success rate smoothed by a trailing mean over `window` evaluations).
    pub fn smoothed(&self, window: usize) -> Vec<(u64, f64)> {
        let xs: Vec<f64> = self.evals.iter().map(|e| e.1).collect();
        self.evals
            .iter()
            .map(|e| e.0)
            .zip(rolling_mean(&xs, window))
            .collect()
    }

    /// (episode, successes, episodes) summed over the trailing `window` evaluations (fewer at
    /// the start): the smoothed curve as exact fractions.
    pub fn window_counts(&self, window: usize) -> Vec<(u64, u64, u64)> {
        let w = window.max(1);
        (0..self.evals.len())
            .map(|i| {
                let lo = (i + 1).saturating_sub(w);
                let successes = self.successes[lo..=i].iter().sum();
                (
                    self.evals[i].0,
                    successes,
                    (i + 1 - lo) as u64 * self.eval_episodes,
                )
            })
            .collect()
    }

    /// The training loss averaged over consecutive blocks of `block` episodes (1-`block`,
    /// `block`+1-2`block`, ...), each at the last episode in it that has a loss.
    pub fn loss_blocks(&self, block: u64) -> Vec<(u64, f64)> {
        let index = |episode: u64| episode.saturating_sub(1) / block.max(1);
        self.losses
            .chunk_by(|a, b| index(a.0) == index(b.0))
            .map(|c| {
                let sum: f64 = c.iter().map(|x| x.1).sum();
                (c[c.len() - 1].0, sum / c.len() as f64)
            })
            .collect()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    pub episode: u64,
    pub ci: MeanCi,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub task: String,
    pub variant: String,
    /// Finished runs: the statistics below are theirs.
    pub seeds: usize,
    /// Runs with evaluations that have not finished (in the curves, not in the statistics:
    /// their last evaluation is not their final one).
    pub unfinished: usize,
    /// Mean over each seed's last `window` evaluations, then across seeds.
    pub final_success: MeanCi,
    /// Episodes until the smoothed curve first reaches the threshold; seeds that never reach it
    /// count at their last evaluated episode.
    pub to_threshold: MeanCi,
    pub reached: usize,
    /// Largest fall of each seed's smoothed curve below an earlier peak ([`largest_fall`]),
    /// across seeds, and the worst seed's (NaN without finished runs).
    pub fall: MeanCi,
    pub worst_fall: f64,
    /// to_threshold mean over the baseline's; NaN unless every seed of both reached the
    /// threshold (a ratio of censored values says nothing).
    pub ratio_to_baseline: f64,
    pub steps_per_second: f64,
    pub wall_hours: f64,
    /// The same episodes to threshold as a time to event (unreached seeds censored).
    pub time_to_event: TimeToEvent,
}

#[derive(Debug, Clone)]
pub struct Report {
    pub name: String,
    pub threshold: f64,
    pub window: usize,
    pub baseline: String,
    pub tasks: Vec<String>,
    pub variants: Vec<String>,
    pub runs: Vec<RunData>,
    /// Tasks whose finished runs have different budgets (their tau is the shortest).
    pub mixed_budgets: Vec<String>,
    /// (task, variant) -> curve
    pub curves: BTreeMap<(String, String), Vec<CurvePoint>>,
    pub summaries: Vec<Summary>,
    pub stats: AggregateReport,
}

/// One variant's aggregate statistics over the tasks where it has finished runs.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantAggregates {
    pub variant: String,
    /// Tasks with at least one finished run, and the finished runs over them.
    pub tasks: Vec<String>,
    pub runs: usize,
    /// IQM, mean, median, optimality gap ([`super::rliable::AGGREGATES`]); empty without data.
    pub values: Vec<Interval>,
    /// P(this variant > the baseline) over the tasks both have; None for the baseline itself
    /// or without common tasks.
    pub improvement: Option<(Interval, usize)>,
    /// Performance profile at [`AggregateReport::taus`].
    pub profile: Vec<Interval>,
    /// (episode, runs, tasks, IQM of the smoothed success over runs with that evaluation).
    pub iqm_curve: Vec<(u64, usize, usize, Interval)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AggregateReport {
    pub resamples: usize,
    pub seed: u64,
    pub taus: Vec<f64>,
    pub variants: Vec<VariantAggregates>,
}

fn parse_f(s: &str) -> f64 {
    s.parse().unwrap_or(f64::NAN)
}

/// The successes behind a success rate of `n` episodes, if it is a whole number of them.
fn success_count(rate: f64, n: u64) -> Option<u64> {
    let k = (rate * n as f64).round();
    ((0.0..=1.0).contains(&rate) && (rate * n as f64 - k).abs() <= 1e-6).then_some(k as u64)
}

/// Reads one run's logs; a run that has not started yet has no evaluations. Each evaluation's
/// success rate must be a whole number of successes out of `eval_episodes`.
pub fn read_run(
    dir: &Path,
    (task, variant, seed): (&str, &str, u64),
    budget: u64,
    eval_episodes: u64,
) -> Result<RunData> {
    let rd = RunDir::new(dir);
    let mut data = RunData {
        task: task.into(),
        variant: variant.into(),
        seed,
        budget,
        evals: Vec::new(),
        successes: Vec::new(),
        eval_episodes,
        episodes_done: 0,
        env_steps: 0,
        wall_seconds: 0.0,
        losses: Vec::new(),
        notes: Vec::new(),
    };
    if crate::store::files::present(&rd.eval_csv())? {
        let (h, rows, torn) = read_csv_whole_rows(&rd.eval_csv())?;
        data.notes.extend(torn);
        let col = |name: &str| h.iter().position(|c| c == name);
        let (Some(ep), Some(sr)) = (col("episode"), col("success_rate")) else {
            anyhow::bail!(
                "{} lacks episode/success_rate columns",
                rd.eval_csv().display()
            );
        };
        for r in rows {
            let e: u64 = r[ep]
                .parse()
                .with_context(|| format!("{}: bad episode '{}'", rd.eval_csv().display(), r[ep]))?;
            let rate = parse_f(&r[sr]);
            let Some(k) = success_count(rate, eval_episodes) else {
                anyhow::bail!(
                    "{}: episode {e}: success_rate '{}' is not a whole number of successes out \
                     of eval.episodes = {eval_episodes}",
                    rd.eval_csv().display(),
                    r[sr]
                );
            };
            data.evals.push((e, rate));
            data.successes.push(k);
        }
    }
    if crate::store::files::present(&rd.train_csv())? {
        let (h, rows, torn) = read_csv_whole_rows(&rd.train_csv())?;
        data.notes.extend(torn);
        let column = |name: &str| h.iter().position(|c| c == name);
        if let (Some(ep), Some(loss)) = (column("episode"), column("mean_loss")) {
            data.losses = rows
                .iter()
                .filter_map(|r| Some((r[ep].parse().ok()?, r[loss].parse::<f64>().ok()?)))
                .filter(|(_, l): &(u64, f64)| l.is_finite())
                .collect();
        }
        if let Some(last) = rows.last() {
            let col = |name: &str| column(name).map(|i| last[i].as_str());
            data.episodes_done = col("episode").and_then(|s| s.parse().ok()).unwrap_or(0);
            data.env_steps = col("env_steps").and_then(|s| s.parse().ok()).unwrap_or(0);
            data.wall_seconds = col("wall_seconds").map(parse_f).unwrap_or(f64::NAN);
        }
    }
    Ok(data)
}

/// Episode at which a smoothed curve ([`RunData::window_counts`]) first reaches `threshold`,
/// or (last episode, false).
pub fn first_reach(counts: &[(u64, u64, u64)], threshold: Threshold) -> Option<(u64, bool)> {
    match counts.iter().find(|c| threshold.reached_by(c.1, c.2)) {
        Some(c) => Some((c.0, true)),
        None => counts.last().map(|c| (c.0, false)),
    }
}

/// The largest fall of a smoothed curve ([`RunData::window_counts`]) below its running peak:
/// max over evaluations of (highest smoothed value so far - smoothed value here), found in
/// exact fractions and rounded once. 0 for a curve that never falls.
pub fn largest_fall(counts: &[(u64, u64, u64)]) -> f64 {
    // Fractions as (numerator, denominator); a/b >= c/d when a d >= c b.
    let at_least = |a: (u128, u128), c: (u128, u128)| a.0 * c.1 >= c.0 * a.1;
    let mut peak: Option<(u128, u128)> = None;
    let mut fall = (0u128, 1u128);
    for &(_, k, n) in counts.iter().filter(|c| c.2 > 0) {
        let here = (u128::from(k), u128::from(n));
        let top = peak.filter(|&p| at_least(p, here)).unwrap_or(here);
        peak = Some(top);
        let drop = (top.0 * here.1 - here.0 * top.1, top.1 * here.1);
        if !at_least(fall, drop) {
            fall = drop;
        }
    }
    fall.0 as f64 / fall.1 as f64
}

pub fn build(sweep: &Sweep) -> Result<Report> {
    let window = sweep.spec.report.window;
    let threshold = sweep.spec.report.threshold;
    let exact = Threshold::exact(threshold).with_context(|| {
        format!("report.threshold {threshold}: must lie in [0, 1] with at most 6 decimals")
    })?;
    let baseline = sweep
        .spec
        .report
        .baseline
        .clone()
        .unwrap_or_else(|| sweep.variants[0].clone());
    let runs = read_runs(sweep);
    let mut curves = BTreeMap::new();
    let mut summaries = Vec::new();
    for task in &sweep.spec.tasks {
        for variant in &sweep.variants {
            let seeds: Vec<&RunData> = runs
                .iter()
                .filter(|r| &r.task == task && &r.variant == variant && !r.evals.is_empty())
                .collect();
            curves.insert((task.clone(), variant.clone()), curve(&seeds, window));
            summaries.push(summarise(task, variant, seeds, window, exact));
        }
    }
    set_ratios(&mut summaries, &baseline);
    let mixed_budgets = time_to_event(
        &mut summaries,
        &runs,
        &baseline,
        sweep.spec.report.resamples,
        sweep.spec.report.bootstrap_seed,
    );
    let stats = aggregate(
        &runs,
        &sweep.spec.tasks,
        &sweep.variants,
        &baseline,
        window,
        sweep.spec.report.resamples,
        sweep.spec.report.bootstrap_seed,
    );
    Ok(Report {
        stats,
        name: sweep.spec.name.clone(),
        threshold,
        window,
        baseline,
        tasks: sweep.spec.tasks.clone(),
        variants: sweep.variants.clone(),
        runs,
        mixed_budgets,
        curves,
        summaries,
    })
}

/// Each run's final score: its successes over its episodes in its last `window` evaluations
/// (one exact fraction, rounded once).
fn final_score(r: &RunData, window: usize) -> f64 {
    let tail = &r.successes[r.successes.len().saturating_sub(window)..];
    tail.iter().sum::<u64>() as f64 / (tail.len() as u64 * r.eval_episodes) as f64
}

/// The rliable statistics: final scores of finished runs; curves over every run's smoothed
/// evaluations.
pub fn aggregate(
    runs: &[RunData],
    tasks: &[String],
    variants: &[String],
    baseline: &str,
    window: usize,
    resamples: usize,
    seed: u64,
) -> AggregateReport {
    // variant -> per task (name, finished runs' final scores), tasks without runs left out.
    let scores = |variant: &str| -> Vec<(String, Vec<f64>)> {
        tasks
            .iter()
            .map(|t| {
                let xs: Vec<f64> = runs
                    .iter()
                    .filter(|r| &r.task == t && r.variant == variant)
                    .filter(|r| r.finished())
                    .map(|r| final_score(r, window))
                    .collect();
                (t.clone(), xs)
            })
            .filter(|(_, xs)| !xs.is_empty())
            .collect()
    };
    let base_scores = scores(baseline);
    let taus = rliable::default_taus();
    let mut out = Vec::new();
    for variant in variants {
        let mine = scores(variant);
        let matrix: Vec<Vec<f64>> = mine.iter().map(|(_, xs)| xs.clone()).collect();
        let rng = |what: &str| stat_rng(seed, what, variant);
        let (values, profile) = if matrix.is_empty() {
            (Vec::new(), Vec::new())
        } else {
            (
                rliable::bootstrap(
                    &matrix,
                    resamples,
                    &mut rng("aggregates"),
                    rliable::aggregates,
                ),
                rliable::bootstrap(&matrix, resamples, &mut rng("profile"), |m| {
                    rliable::profile(m, &taus)
                }),
            )
        };
        let improvement = if variant == baseline {
            None
        } else {
            improvement(&mine, &base_scores, resamples, seed, variant)
        };
        let iqm_curve = iqm_curve(runs, variant, window, resamples, seed);
        out.push(VariantAggregates {
            variant: variant.clone(),
            runs: matrix.iter().map(Vec::len).sum(),
            tasks: mine.into_iter().map(|(t, _)| t).collect(),
            values,
            improvement,
            profile,
            iqm_curve,
        });
    }
    AggregateReport {
        resamples,
        seed,
        taus,
        variants: out,
    }
}

/// The bootstrap stream of one statistic of one variant.
fn stat_rng(seed: u64, what: &str, variant: &str) -> crate::rng::Rng {
    crate::rng::stream(seed, &format!("{what}/{variant}"), 0)
}

/// P(`mine` > the baseline's scores) over the tasks both have, and how many (None: none).
fn improvement(
    mine: &[(String, Vec<f64>)],
    base_scores: &[(String, Vec<f64>)],
    resamples: usize,
    seed: u64,
    variant: &str,
) -> Option<(Interval, usize)> {
    let rng = |what: &str| stat_rng(seed, what, variant);
    let (x, y): (Vec<Vec<f64>>, Vec<Vec<f64>>) = mine
        .iter()
        .filter_map(|(t, xs)| {
            base_scores
                .iter()
                .find(|(b, _)| b == t)
                .map(|(_, ys)| (xs.clone(), ys.clone()))
        })
        .unzip();
    (!x.is_empty()).then(|| {
        let n = x.len();
        let i = rliable::bootstrap_pair(
            &x,
            &y,
            resamples,
            &mut rng("improvement"),
            rliable::probability_of_improvement,
        );
        (i, n)
    })
}

/// The IQM curve: at each evaluation episode, every run's smoothed success there.
fn iqm_curve(
    runs: &[RunData],
    variant: &str,
    window: usize,
    resamples: usize,
    seed: u64,
) -> Vec<(u64, usize, usize, Interval)> {
    let rng = |what: &str| stat_rng(seed, what, variant);
    let mut at: BTreeMap<u64, BTreeMap<&str, Vec<f64>>> = BTreeMap::new();
    for r in runs.iter().filter(|r| r.variant == variant) {
        for (e, v) in r.smoothed(window) {
            at.entry(e)
                .or_default()
                .entry(r.task.as_str())
                .or_default()
                .push(v);
        }
    }
    at.into_iter()
        .map(|(episode, per_task)| {
            let m: Vec<Vec<f64>> = per_task.into_values().collect();
            let n = m.iter().map(Vec::len).sum();
            let i = rliable::bootstrap(&m, resamples, &mut rng("iqm_curve"), |m| {
                vec![rliable::iqm(m)]
            })[0];
            (episode, n, m.len(), i)
        })
        .collect()
}

/// Episodes at which a curve's number of runs changes: "n runs from episode e".
pub fn run_count_changes(points: &[(u64, usize)]) -> Vec<(u64, usize)> {
    let mut out: Vec<(u64, usize)> = Vec::new();
    for &(e, n) in points {
        if out.last().map(|l| l.1) != Some(n) {
            out.push((e, n));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A finished run whose evaluations (every 10 episodes) had these successes out of `n`.
    fn run(successes: &[u64], n: u64) -> RunData {
        let episodes = 10 * successes.len() as u64;
        RunData {
            task: "t".into(),
            variant: "v".into(),
            seed: 0,
            budget: episodes,
            evals: (1..=successes.len() as u64)
                .zip(successes)
                .map(|(i, k)| (10 * i, *k as f64 / n as f64))
                .collect(),
            successes: successes.to_vec(),
            eval_episodes: n,
            episodes_done: episodes,
            env_steps: 0,
            wall_seconds: 0.0,
            losses: Vec::new(),
            notes: Vec::new(),
        }
    }

    #[test]
    fn a_window_summing_to_exactly_the_threshold_reaches_it() {
        let t = Threshold::exact(0.8).unwrap();
        // 7 + 6 + 8 + 10 + 9 = 40 of 50: exactly 0.8 at episode 50. The float mean of the rates
        // is 0.7999999999999999 there, which the old comparison counted as not reached.
        let exact = run(&[7, 6, 8, 10, 9, 9], 10);
        assert_eq!(
            exact.window_counts(5),
            [
                (10, 7, 10),
                (20, 13, 20),
                (30, 21, 30),
                (40, 31, 40),
                (50, 40, 50),
                (60, 42, 50)
            ]
        );
        assert!(exact.smoothed(5)[4].1 < 0.8);
        assert_eq!(first_reach(&exact.window_counts(5), t), Some((50, true)));
        // A hair below: 39 of 50, then 6 + 8 + 10 + 8 + 7 = 39 of 50 again.
        let below = run(&[7, 6, 8, 10, 8, 7], 10);
        assert_eq!(first_reach(&below.window_counts(5), t), Some((60, false)));
        // And with 1000 episodes per evaluation, 3999 of 5000 (0.7998) is still below.
        let fine = run(&[700, 600, 800, 1000, 899], 1000);
        assert_eq!(first_reach(&fine.window_counts(5), t), Some((50, false)));
        assert_eq!(first_reach(&[], t), None);
    }

    #[test]
    fn largest_fall_is_exact() {
        // Smoothed 0.7, 0.65, 0.7, 0.775, 0.8, 0.84: the one fall, 0.7 - 0.65, is 1/20 exactly
        // (in floats 0.7 - (0.7 + 0.6) / 2 is 0.05000000000000004).
        assert_eq!(
            largest_fall(&run(&[7, 6, 8, 10, 9, 9], 10).window_counts(5)),
            0.05
        );
        // Window 2 over 9, 10, 1, 2, 10, 10 (of 10): 0.9, 0.95, 0.55, 0.15, 0.6, 1: peak 0.95,
        // largest fall 0.8 (to 0.15).
        let r = run(&[9, 10, 1, 2, 10, 10], 10);
        assert_eq!(largest_fall(&r.window_counts(2)), 0.8);
        assert_eq!(largest_fall(&run(&[1, 2, 3], 10).window_counts(1)), 0.0);
        assert_eq!(largest_fall(&[]), 0.0);
    }

    #[test]
    fn a_rate_that_is_not_a_count_of_the_episodes_is_refused() {
        assert_eq!(success_count(0.7, 10), Some(7));
        assert_eq!(success_count(1.0 / 3.0, 3), Some(1));
        assert_eq!(success_count(0.0, 4), Some(0));
        assert_eq!(success_count(0.25, 10), None);
        assert_eq!(success_count(1.1, 10), None);
        assert_eq!(success_count(f64::NAN, 10), None);
        let dir = std::env::temp_dir().join(format!("report_rate_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("eval.csv"),
            "episode,env_steps,success_rate\n10,0,0.5\n20,0,0.25\n",
        )
        .unwrap();
        let e = read_run(&dir, ("t", "v", 0), 20, 10)
            .unwrap_err()
            .to_string();
        assert!(
            e.ends_with(
                "eval.csv: episode 20: success_rate '0.25' is not a whole number of \
                         successes out of eval.episodes = 10"
            ),
            "{e}"
        );
        let ok = read_run(&dir, ("t", "v", 0), 20, 4).unwrap();
        assert_eq!((ok.successes, ok.eval_episodes), (vec![2, 1], 4));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
