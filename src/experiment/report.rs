//! `runner report <sweep folder>`: learning curves with intervals, tables and figures.
//!
//! Per task and variant: each seed's greedy-evaluation success rate is smoothed by a trailing
//! rolling mean, then seeds are aggregated on the common evaluation grid (mean and 95%
//! Student-t interval). Partial sweeps report what they have.

use super::rliable::{self, Interval};
use super::stats::{mean_ci, rolling_mean, MeanCi};
use super::sweep::Sweep;
use crate::store::csv::{fmt_num, read_csv_whole_rows};
use crate::store::run_folder::RunDir;
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What one run has logged so far.
#[derive(Debug, Clone, PartialEq)]
pub struct RunData {
    pub task: String,
    pub variant: String,
    pub seed: u64,
    pub budget: u64,
    /// (episode, success rate) of each evaluation.
    pub evals: Vec<(u64, f64)>,
    pub episodes_done: u64,
    pub env_steps: u64,
    pub wall_seconds: f64,
    /// What the report had to leave out of this run (torn rows, unreadable files).
    pub notes: Vec<String>,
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
    pub seeds: usize,
    /// Mean over each seed's last `window` evaluations, then across seeds.
    pub final_success: MeanCi,
    /// Episodes until the smoothed curve first reaches the threshold (censored at the last
    /// evaluated episode for seeds that never reach it).
    pub to_threshold: MeanCi,
    pub reached: usize,
    /// to_threshold mean over the baseline's; NaN unless every seed of both reached the
    /// threshold (a ratio of censored values says nothing).
    pub ratio_to_baseline: f64,
    pub steps_per_second: f64,
    pub wall_hours: f64,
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

/// Reads one run's logs; a run that has not started yet has no evaluations.
pub fn read_run(dir: &Path, task: &str, variant: &str, seed: u64, budget: u64) -> Result<RunData> {
    let rd = RunDir::new(dir);
    let mut data = RunData {
        task: task.into(),
        variant: variant.into(),
        seed,
        budget,
        evals: Vec::new(),
        episodes_done: 0,
        env_steps: 0,
        wall_seconds: 0.0,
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
            data.evals.push((e, parse_f(&r[sr])));
        }
    }
    if crate::store::files::present(&rd.train_csv())? {
        let (h, rows, torn) = read_csv_whole_rows(&rd.train_csv())?;
        data.notes.extend(torn);
        if let Some(last) = rows.last() {
            let col = |name: &str| h.iter().position(|c| c == name).map(|i| last[i].as_str());
            data.episodes_done = col("episode").and_then(|s| s.parse().ok()).unwrap_or(0);
            data.env_steps = col("env_steps").and_then(|s| s.parse().ok()).unwrap_or(0);
            data.wall_seconds = col("wall_seconds").map(parse_f).unwrap_or(f64::NAN);
        }
    }
    Ok(data)
}

/// Episode at which a smoothed curve first reaches `threshold`, or (last episode, false).
fn first_reach(evals: &[(u64, f64)], window: usize, threshold: f64) -> Option<(u64, bool)> {
    let xs: Vec<f64> = evals.iter().map(|e| e.1).collect();
    let smooth = rolling_mean(&xs, window);
    for (i, s) in smooth.iter().enumerate() {
        if *s >= threshold {
            return Some((evals[i].0, true));
        }
    }
    evals.last().map(|e| (e.0, false))
}

pub fn build(sweep: &Sweep) -> Result<Report> {
    let window = sweep.spec.report.window;
    let threshold = sweep.spec.report.threshold;
    let baseline = sweep
        .spec
        .report
        .baseline
        .clone()
        .unwrap_or_else(|| sweep.variants[0].clone());
    let mut runs = Vec::new();
    for r in &sweep.runs {
        // A run that cannot be read is left out with its reason; the others are reported.
        let data = read_run(
            &r.dir,
            &r.spec.task,
            &r.spec.variant,
            r.spec.seed,
            r.spec.episodes,
        )
        .unwrap_or_else(|e| RunData {
            task: r.spec.task.clone(),
            variant: r.spec.variant.clone(),
            seed: r.spec.seed,
            budget: r.spec.episodes,
            evals: Vec::new(),
            episodes_done: 0,
            env_steps: 0,
            wall_seconds: 0.0,
            notes: vec![format!("{}: left out: {e:#}", r.dir.display())],
        });
        runs.push(data);
    }
    let mut curves = BTreeMap::new();
    let mut summaries = Vec::new();
    for task in &sweep.spec.tasks {
        for variant in &sweep.variants {
            let seeds: Vec<&RunData> = runs
                .iter()
                .filter(|r| &r.task == task && &r.variant == variant && !r.evals.is_empty())
                .collect();
            let smoothed: Vec<BTreeMap<u64, f64>> = seeds
                .iter()
                .map(|r| {
                    let xs: Vec<f64> = r.evals.iter().map(|e| e.1).collect();
                    r.evals
                        .iter()
                        .map(|e| e.0)
                        .zip(rolling_mean(&xs, window))
                        .collect()
                })
                .collect();
            let grid: std::collections::BTreeSet<u64> =
                smoothed.iter().flat_map(|m| m.keys().copied()).collect();
            let curve: Vec<CurvePoint> = grid
                .iter()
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
                .collect();
            curves.insert((task.clone(), variant.clone()), curve);

            let finals: Vec<f64> = seeds.iter().map(|r| final_score(r, window)).collect();
            let reach: Vec<(u64, bool)> = seeds
                .iter()
                .filter_map(|r| first_reach(&r.evals, window, threshold))
                .collect();
            let to_threshold = mean_ci(&reach.iter().map(|r| r.0 as f64).collect::<Vec<_>>());
            let sps: Vec<f64> = seeds
                .iter()
                .filter(|r| r.wall_seconds > 0.0)
                .map(|r| r.env_steps as f64 / r.wall_seconds)
                .collect();
            let wall: Vec<f64> = seeds.iter().map(|r| r.wall_seconds).collect();
            summaries.push(Summary {
                task: task.clone(),
                variant: variant.clone(),
                seeds: seeds.len(),
                final_success: mean_ci(&finals),
                to_threshold,
                reached: reach.iter().filter(|r| r.1).count(),
                ratio_to_baseline: f64::NAN,
                steps_per_second: mean_ci(&sps).mean,
                wall_hours: mean_ci(&wall).mean / 3600.0,
            });
        }
    }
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
        curves,
        summaries,
    })
}

/// Each run's final score: the mean of its last `window` evaluations.
fn final_score(r: &RunData, window: usize) -> f64 {
    let tail = &r.evals[r.evals.len().saturating_sub(window)..];
    tail.iter().map(|e| e.1).sum::<f64>() / tail.len() as f64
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
    let finished = |r: &&RunData| !r.evals.is_empty() && r.episodes_done >= r.budget;
    // variant -> per task (name, finished runs' final scores), tasks without runs left out.
    let scores = |variant: &str| -> Vec<(String, Vec<f64>)> {
        tasks
            .iter()
            .map(|t| {
                let xs: Vec<f64> = runs
                    .iter()
                    .filter(|r| &r.task == t && r.variant == variant)
                    .filter(finished)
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
        let rng = |what: &str| crate::rng::stream(seed, &format!("{what}/{variant}"), 0);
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
        };
        // The IQM curve: at each evaluation episode, every run's smoothed success there.
        let mut at: BTreeMap<u64, BTreeMap<&str, Vec<f64>>> = BTreeMap::new();
        for r in runs.iter().filter(|r| &r.variant == variant) {
            let xs: Vec<f64> = r.evals.iter().map(|e| e.1).collect();
            for (e, v) in r.evals.iter().zip(rolling_mean(&xs, window)) {
                at.entry(e.0)
                    .or_default()
                    .entry(r.task.as_str())
                    .or_default()
                    .push(v);
            }
        }
        let iqm_curve = at
            .into_iter()
            .map(|(episode, per_task)| {
                let m: Vec<Vec<f64>> = per_task.into_values().collect();
                let n = m.iter().map(Vec::len).sum();
                let i = rliable::bootstrap(&m, resamples, &mut rng("iqm_curve"), |m| {
                    vec![rliable::iqm(m)]
                })[0];
                (episode, n, m.len(), i)
            })
            .collect();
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

fn fmt_interval(i: &Interval, digits: usize) -> String {
    if i.lo.is_nan() {
        format!("{:.*}", digits, i.point)
    } else {
        format!(
            "{:.*} [{:.*}, {:.*}]",
            digits, i.point, digits, i.lo, digits, i.hi
        )
    }
}

fn rliable_csv(r: &Report) -> String {
    let s = &r.stats;
    let mut out =
        String::from("variant,statistic,tasks,runs,value,ci_low,ci_high,resamples,seed\n");
    for v in &s.variants {
        let mut row = |name: &str, i: &Interval, tasks: usize| {
            out.push_str(&format!(
                "{},{name},{tasks},{},{},{},{},{},{}\n",
                v.variant,
                v.runs,
                fmt_num(i.point),
                fmt_num(i.lo),
                fmt_num(i.hi),
                s.resamples,
                s.seed
            ));
        };
        for (name, i) in rliable::AGGREGATES.iter().zip(&v.values) {
            row(name, i, v.tasks.len());
        }
        if let Some((i, n)) = &v.improvement {
            row(
                &format!("probability_of_improvement_over_{}", r.baseline),
                i,
                *n,
            );
        }
    }
    out
}

fn profiles_csv(r: &Report) -> String {
    let mut out = String::from("variant,tau,fraction_above,ci_low,ci_high\n");
    for v in &r.stats.variants {
        for (tau, i) in r.stats.taus.iter().zip(&v.profile) {
            out.push_str(&format!(
                "{},{tau},{},{},{}\n",
                v.variant,
                fmt_num(i.point),
                fmt_num(i.lo),
                fmt_num(i.hi)
            ));
        }
    }
    out
}

fn iqm_curves_csv(r: &Report) -> String {
    let mut out = String::from("variant,episode,runs,tasks,iqm,ci_low,ci_high\n");
    for v in &r.stats.variants {
        for (e, n, t, i) in &v.iqm_curve {
            out.push_str(&format!(
                "{},{e},{n},{t},{},{},{}\n",
                v.variant,
                fmt_num(i.point),
                fmt_num(i.lo),
                fmt_num(i.hi)
            ));
        }
    }
    out
}

fn rliable_md(r: &Report) -> String {
    let s = &r.stats;
    let mut out = format!(
        "## Aggregate statistics over tasks\n\nAfter Agarwal et al. (NeurIPS 2021) and their rliable \
         library. Score of a run: its final success (mean of its last {} evaluations); only \
         finished runs count. IQM: 25% trimmed mean of all runs of all tasks pooled; mean and \
         median: of the per-task mean scores; optimality gap: 1 minus the pooled mean of \
         min(score, 1). Intervals: 95% stratified bootstrap percentile intervals (runs resampled \
         within each task, tasks fixed), {} resamples, seed {}. A variant's statistics cover the \
         tasks where it has finished runs (column tasks).\n\n\
         | variant | tasks | runs | IQM | mean | median | optimality gap | P(variant > {}) |\n\
         |---|---|---|---|---|---|---|---|\n",
        r.window, s.resamples, s.seed, r.baseline
    );
    for v in &s.variants {
        let cell = |k: usize| {
            v.values
                .get(k)
                .map_or_else(|| "-".to_string(), |i| fmt_interval(i, 2))
        };
        let poi = match &v.improvement {
            Some((i, n)) if *n == v.tasks.len() => fmt_interval(i, 2),
            Some((i, n)) => format!("{} ({n} tasks)", fmt_interval(i, 2)),
            None if v.variant == r.baseline => "baseline".into(),
            None => "-".into(),
        };
        out.push_str(&format!(
            "| {} | {}/{} | {} | {} | {} | {} | {} | {} |\n",
            v.variant,
            v.tasks.len(),
            r.tasks.len(),
            v.runs,
            cell(0),
            cell(1),
            cell(2),
            cell(3),
            poi
        ));
    }
    out.push_str(
        "\nP(variant > baseline): per task the probability that a run of the variant scores \
         above a run of the baseline (Mann-Whitney U over all pairs, ties count half), averaged \
         over the tasks both have; its interval resamples both sides independently within each \
         task.\n\n![performance profiles](profiles.png)\n\n\
         Performance profiles (profiles.csv): the fraction of runs scoring above tau, averaged \
         over tasks.\n\n![IQM curves](iqm_curves.png)\n\n\
         IQM curves (iqm_curves.csv): at each evaluation, the IQM of the smoothed success of \
         every run (finished or not) with that evaluation, over all tasks.\n",
    );
    let mut changes = String::new();
    for v in &s.variants {
        let pts: Vec<(u64, usize)> = v.iqm_curve.iter().map(|p| (p.0, p.1)).collect();
        let c = run_count_changes(&pts);
        if c.len() > 1 {
            let parts: Vec<String> = c
                .iter()
                .map(|(e, n)| format!("{n} from episode {e}"))
                .collect();
            changes.push_str(&format!("- {}: {}\n", v.variant, parts.join(", ")));
        }
    }
    if !changes.is_empty() {
        out.push_str(&format!(
            "\nThe number of runs behind these curves changes (runs that have not reached an \
             evaluation yet):\n\n{changes}"
        ));
    }
    out
}

/// "mean [lo, hi]", the interval clipped to `range` (success rates live in [0, 1]).
fn fmt_ci(c: &MeanCi, digits: usize, range: (f64, f64)) -> String {
    if c.n == 0 {
        "-".into()
    } else if c.lo.is_nan() {
        format!("{:.*}", digits, c.mean)
    } else {
        let (lo, hi) = (c.lo.max(range.0), c.hi.min(range.1));
        format!(
            "{:.*} [{:.*}, {:.*}]",
            digits, c.mean, digits, lo, digits, hi
        )
    }
}

fn curves_csv(r: &Report) -> String {
    let mut s = String::from("task,variant,episode,seeds,mean,ci_low,ci_high\n");
    for ((task, variant), curve) in &r.curves {
        for p in curve {
            s.push_str(&format!(
                "{task},{variant},{},{},{},{},{}\n",
                p.episode,
                p.ci.n,
                fmt_num(p.ci.mean),
                fmt_num(p.ci.lo),
                fmt_num(p.ci.hi)
            ));
        }
    }
    s
}

/// Raw per-run evaluation success rates: one row per run, one column per evaluation episode.
fn scores_csv(r: &Report) -> String {
    let grid: std::collections::BTreeSet<u64> = r
        .runs
        .iter()
        .flat_map(|x| x.evals.iter().map(|e| e.0))
        .collect();
    let mut s = String::from("task,variant,seed");
    for e in &grid {
        s.push_str(&format!(",{e}"));
    }
    s.push('\n');
    for run in &r.runs {
        s.push_str(&format!("{},{},{}", run.task, run.variant, run.seed));
        let m: BTreeMap<u64, f64> = run.evals.iter().copied().collect();
        for e in &grid {
            s.push(',');
            if let Some(v) = m.get(e) {
                s.push_str(&fmt_num(*v));
            }
        }
        s.push('\n');
    }
    s
}

fn summary_csv(r: &Report) -> String {
    let mut s = String::from(
        "task,variant,seeds,final_success,final_ci_low,final_ci_high,episodes_to_threshold,\
         threshold_ci_low,threshold_ci_high,seeds_reached,ratio_to_baseline,steps_per_second,wall_hours\n",
    );
    for x in &r.summaries {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            x.task,
            x.variant,
            x.seeds,
            fmt_num(x.final_success.mean),
            fmt_num(x.final_success.lo),
            fmt_num(x.final_success.hi),
            fmt_num(x.to_threshold.mean),
            fmt_num(x.to_threshold.lo),
            fmt_num(x.to_threshold.hi),
            x.reached,
            fmt_num(x.ratio_to_baseline),
            fmt_num(x.steps_per_second),
            fmt_num(x.wall_hours)
        ));
    }
    s
}

/// A number with `digits` decimals, or "-" where there is none (NaN).
fn dash_or(x: f64, digits: usize) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.digits$}")
    }
}

fn summary_md(r: &Report) -> String {
    let mut s = format!("# {}: results\n\n", r.name);
    let done: usize = r
        .runs
        .iter()
        .filter(|x| x.episodes_done >= x.budget)
        .count();
    s.push_str(&format!(
        "{} of {} runs finished. Success is the greedy-evaluation success rate. Each seed's curve \
         is smoothed by a trailing rolling mean over {} evaluations; intervals are 95% Student-t \
         intervals across seeds (n = seeds with data; none for n = 1). Final success: mean of each \
         seed's last {} evaluations. Episodes to threshold: first evaluation at which the smoothed \
         curve reaches {}; seeds that never reach it count at their last evaluated episode \
         (marked with >=). Ratio: episodes to threshold over {}'s, when every seed of both \
         reached it. Intervals in this table are clipped to the possible range; summary.csv \
         has them unclipped.\n\n",
        done,
        r.runs.len(),
        r.window,
        r.window,
        r.threshold,
        r.baseline
    ));
    s.push_str("![learning curves](figure.png)\n\n");
    for task in &r.tasks {
        s.push_str(&format!(
            "## {task}\n\n| variant | seeds | final success | episodes to {} | reached | ratio to {} | steps/s | wall h |\n|---|---|---|---|---|---|---|---|\n",
            r.threshold, r.baseline
        ));
        for x in r.summaries.iter().filter(|x| &x.task == task) {
            let censored = x.reached < x.to_threshold.n;
            s.push_str(&format!(
                "| {} | {} | {} | {}{} | {}/{} | {} | {} | {} |\n",
                x.variant,
                x.seeds,
                fmt_ci(&x.final_success, 2, (0.0, 1.0)),
                if censored { ">= " } else { "" },
                fmt_ci(&x.to_threshold, 0, (0.0, f64::INFINITY)),
                x.reached,
                x.seeds,
                if x.ratio_to_baseline.is_nan() {
                    "-".to_string()
                } else {
                    format!("{:.2}", x.ratio_to_baseline)
                },
                dash_or(x.steps_per_second, 0),
                dash_or(x.wall_hours, 2)
            ));
        }
        s.push('\n');
    }
    s.push_str(&rliable_md(r));
    s.push('\n');
    let mut changes = String::new();
    for ((task, variant), curve) in &r.curves {
        let pts: Vec<(u64, usize)> = curve.iter().map(|p| (p.episode, p.ci.n)).collect();
        let c = run_count_changes(&pts);
        if c.len() > 1 {
            let parts: Vec<String> = c
                .iter()
                .map(|(e, n)| format!("{n} from episode {e}"))
                .collect();
            changes.push_str(&format!("- {task} {variant}: {}\n", parts.join(", ")));
        }
    }
    if !changes.is_empty() {
        s.push_str(&format!(
            "## Seeds behind the learning curves\n\nWhere a curve's number of seeds changes \
             (marked n = k in the figure):\n\n{changes}\n"
        ));
    }
    let notes: Vec<&String> = r.runs.iter().flat_map(|x| &x.notes).collect();
    if !notes.is_empty() {
        s.push_str("## Notes\n\n");
        for n in notes {
            s.push_str(&format!("- {n}\n"));
        }
    }
    s
}

/// Writes curves.csv, scores.csv, summary.csv, summary.md, figure.png and figure.svg, the
/// aggregate statistics (rliable.csv, profiles.csv, iqm_curves.csv, profiles.png,
/// iqm_curves.png) into
/// `<sweep>/report/`; returns that folder.
pub fn write(report: &Report, sweep_dir: &Path) -> Result<PathBuf> {
    let dir = sweep_dir.join("report");
    std::fs::create_dir_all(&dir)?;
    let put = |name: &str, text: String| {
        crate::store::files::write_atomic(&dir.join(name), text.as_bytes())
            .with_context(|| format!("cannot write {}", dir.join(name).display()))
    };
    put("curves.csv", curves_csv(report))?;
    put("scores.csv", scores_csv(report))?;
    put("summary.csv", summary_csv(report))?;
    put("summary.md", summary_md(report))?;
    put("rliable.csv", rliable_csv(report))?;
    put("profiles.csv", profiles_csv(report))?;
    put("iqm_curves.csv", iqm_curves_csv(report))?;
    super::figure::draw(report, &dir.join("figure.png"), &dir.join("figure.svg"))?;
    super::figure::draw_aggregates(report, &dir)?;
    Ok(dir)
}
