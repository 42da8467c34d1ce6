//! `runner report <sweep folder>`: learning curves with intervals, tables and figures.
//!
//! Per task and variant: each seed's greedy-evaluation success rate is smoothed by a trailing
//! rolling mean, then seeds are aggregated on the common evaluation grid (mean and 95%
//! Student-t interval). Partial sweeps report what they have.

use super::metrics::{fmt_num, read_csv_whole_rows};
use super::run::RunDir;
use super::stats::{mean_ci, rolling_mean, MeanCi};
use super::sweep::Sweep;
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
    if super::run::present(&rd.eval_csv())? {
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
    if super::run::present(&rd.train_csv())? {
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

            let finals: Vec<f64> = seeds
                .iter()
                .map(|r| {
                    let tail = &r.evals[r.evals.len().saturating_sub(window)..];
                    tail.iter().map(|e| e.1).sum::<f64>() / tail.len() as f64
                })
                .collect();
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
    Ok(Report {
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
                "| {} | {} | {} | {}{} | {}/{} | {} | {:.0} | {:.2} |\n",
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
                x.steps_per_second,
                x.wall_hours
            ));
        }
        s.push('\n');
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

/// Writes curves.csv, scores.csv, summary.csv, summary.md, figure.png and figure.svg into
/// `<sweep>/report/`; returns that folder.
pub fn write(report: &Report, sweep_dir: &Path) -> Result<PathBuf> {
    let dir = sweep_dir.join("report");
    std::fs::create_dir_all(&dir)?;
    let put = |name: &str, text: String| {
        super::checkpoint::write_atomic(&dir.join(name), text.as_bytes())
            .with_context(|| format!("cannot write {}", dir.join(name).display()))
    };
    put("curves.csv", curves_csv(report))?;
    put("scores.csv", scores_csv(report))?;
    put("summary.csv", summary_csv(report))?;
    put("summary.md", summary_md(report))?;
    super::figure::draw(report, &dir.join("figure.png"), &dir.join("figure.svg"))?;
    Ok(dir)
}
