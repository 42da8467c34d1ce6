//! The report's files: the csv tables, the markdown summary and the figures, written into
//! `<sweep>/report/`.

use super::{run_count_changes, Report};
use crate::experiment::rliable::{self, Interval};
use crate::experiment::stats::MeanCi;
use crate::store::csv::fmt_num;
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `x` with `digits` decimals, a half rounded away from zero. A value within 1e-9 of a half
/// counts as one: an exact fraction such as 3/40 is a half at 2 decimals, but its nearest float
/// lies just below 0.075 and would print as 0.07.
fn fixed(x: f64, digits: usize) -> String {
    let scale = 10f64.powi(digits as i32);
    let y = x * scale;
    if ((y - y.trunc()).abs() - 0.5).abs() < 1e-9 {
        format!("{:.*}", digits, (y.trunc() + y.signum()) / scale)
    } else {
        format!("{x:.digits$}")
    }
}

fn fmt_interval(i: &Interval, digits: usize) -> String {
    if i.lo.is_nan() {
        fixed(i.point, digits)
    } else {
        format!(
            "{} [{}, {}]",
            fixed(i.point, digits),
            fixed(i.lo, digits),
            fixed(i.hi, digits)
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
        fixed(c.mean, digits)
    } else {
        let (lo, hi) = (c.lo.max(range.0), c.hi.min(range.1));
        format!(
            "{} [{}, {}]",
            fixed(c.mean, digits),
            fixed(lo, digits),
            fixed(hi, digits)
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
         threshold_ci_low,threshold_ci_high,seeds_reached,ratio_to_baseline,steps_per_second,wall_hours,\
         unfinished,largest_fall,fall_ci_low,fall_ci_high,worst_fall,\
         km_median_to_threshold,km_median_ci_low,km_median_ci_high,\
         restricted_mean_to_threshold,restricted_mean_ci_low,restricted_mean_ci_high,\
         restricted_mean_tau,restricted_mean_ratio_to_baseline,restricted_mean_ratio_ci_low,\
         restricted_mean_ratio_ci_high,logrank_chi2,logrank_p\n",
    );
    let episode = |e: Option<u64>| e.map_or_else(String::new, |e| e.to_string());
    for x in &r.summaries {
        let t = &x.time_to_event;
        let nan = Interval {
            point: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
        let ratio = t.ratio_to_baseline.unwrap_or(nan);
        let (chi2, p) = t.log_rank.map_or((f64::NAN, f64::NAN), |l| (l.chi2, l.p));
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},\
             {},{},{},{},{},{},{},{},{},{},{},{}\n",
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
            fmt_num(x.wall_hours),
            x.unfinished,
            fmt_num(x.fall.mean),
            fmt_num(x.fall.lo),
            fmt_num(x.fall.hi),
            fmt_num(x.worst_fall),
            episode(t.median.point),
            episode(t.median.lo),
            episode(t.median.hi),
            fmt_num(t.restricted_mean.point),
            fmt_num(t.restricted_mean.lo),
            fmt_num(t.restricted_mean.hi),
            episode((x.seeds > 0).then_some(t.tau)),
            fmt_num(ratio.point),
            fmt_num(ratio.lo),
            fmt_num(ratio.hi),
            fmt_num(chi2),
            fmt_num(p)
        ));
    }
    s
}

/// A number with `digits` decimals, or "-" where there is none (NaN).
fn dash_or(x: f64, digits: usize) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        fixed(x, digits)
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
         curve reaches {} (its window's successes at least the threshold times its episodes, \
         compared exactly); seeds that never reach it count at their last evaluated episode \
         (marked with >=; the time-to-event tables below censor them instead). Ratio: episodes to threshold over {}'s, when every seed of both \
         reached it. Largest fall: how far each seed's smoothed curve fell below its own earlier \
         peak at its worst (0 if it never fell), across seeds, with the worst seed's in \
         parentheses: a collapse shows here. The tables count finished runs only (\"+k unfinished\": runs still \
         training, whose last evaluation is not their final one; the curves show them). Intervals in this table are clipped to the possible range; summary.csv \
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
            "## {task}\n\n| variant | seeds | final success | mean episodes to {} (unreached seeds counted at their last evaluation) | reached | ratio to {} | largest fall (worst seed) | steps/s | wall h |\n|---|---|---|---|---|---|---|---|---|\n",
            r.threshold, r.baseline
        ));
        for x in r.summaries.iter().filter(|x| &x.task == task) {
            let censored = x.reached < x.to_threshold.n;
            s.push_str(&format!(
                "| {} | {} | {} | {}{} | {}/{} | {} | {} | {} | {} |\n",
                x.variant,
                if x.unfinished > 0 {
                    format!("{} (+{} unfinished)", x.seeds, x.unfinished)
                } else {
                    x.seeds.to_string()
                },
                fmt_ci(&x.final_success, 2, (0.0, 1.0)),
                if censored { ">= " } else { "" },
                fmt_ci(&x.to_threshold, 0, (0.0, f64::INFINITY)),
                x.reached,
                x.seeds,
                if x.ratio_to_baseline.is_nan() {
                    "-".to_string()
                } else {
                    fixed(x.ratio_to_baseline, 2)
                },
                if x.fall.n == 0 {
                    "-".to_string()
                } else {
                    format!(
                        "{} ({})",
                        fmt_ci(&x.fall, 2, (0.0, 1.0)),
                        fixed(x.worst_fall, 2)
                    )
                },
                dash_or(x.steps_per_second, 0),
                dash_or(x.wall_hours, 2)
            ));
        }
        s.push('\n');
    }
    s.push_str(&time_to_event_md(r));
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

/// An episode, or what stands for one that does not exist.
fn episode_or(e: Option<u64>, none: &str) -> String {
    e.map_or_else(|| none.to_string(), |e| e.to_string())
}

fn time_to_event_md(r: &Report) -> String {
    let t = r.threshold;
    let mut s = format!(
        "## Episodes to {t} as a time to event\n\n\
         The mean episodes to {t} above counts a seed that never reaches {t} at its last \
         evaluation, which biases it low and gives its t-interval no meaning. Here such a seed \
         is censored there: known only not to have reached {t} by then. Finished runs only. \
         Kaplan-Meier estimate of the fraction of seeds that have reached {t} by each episode \
         (km.png; shaded: pointwise 95% interval on the log-log scale). Median: the first \
         evaluation episode where that fraction is at least one half, with a 95% interval \
         (Brookmeyer-Crowley, from the log-log interval); \"not reached\" where the estimate or \
         an interval edge never gets there. Restricted mean: the area under the fraction not yet \
         reached from 0 to tau, the budget (the mean of min(episodes to {t}, tau); for seeds \
         evaluated up to the budget it equals the mean above, with an interval that means \
         something), with a 95% bootstrap percentile interval over seeds ({} resamples, seed {}; with few \
         seeds such an interval is too narrow). Ratio: restricted mean over {}'s, both resampled independently. Log-rank: chi-square (1 \
         degree of freedom) and p-value of the test that the variant reaches {t} at {}'s rate \
         (the chi-square approximation is rough with few seeds).\n\n\
         ![fraction of seeds reaching the threshold](km.png)\n\n",
        r.stats.resamples, r.stats.seed, r.baseline, r.baseline
    );
    if !r.mixed_budgets.is_empty() {
        s.push_str(&format!(
            "Finished runs of {} have different budgets: tau is the shortest.\n\n",
            r.mixed_budgets.join(", ")
        ));
    }
    for task in &r.tasks {
        let mine: Vec<_> = r.summaries.iter().filter(|x| &x.task == task).collect();
        let tau = mine
            .iter()
            .find(|x| x.seeds > 0)
            .map_or_else(|| "-".into(), |x| x.time_to_event.tau.to_string());
        s.push_str(&format!(
            "### {task}\n\n| variant | seeds | reached | median episodes to {t} | restricted mean \
             episodes to {t} (tau {tau}) | ratio to {} | log-rank vs {} |\n\
             |---|---|---|---|---|---|---|\n",
            r.baseline, r.baseline
        ));
        for x in mine {
            let e = &x.time_to_event;
            let nr = |e: Option<u64>| episode_or(e, "not reached");
            let median = match e.median {
                _ if x.seeds == 0 => "-".to_string(),
                m if m.lo.is_none() => "not reached".to_string(),
                m => format!("{} [{}, {}]", nr(m.point), nr(m.lo), nr(m.hi)),
            };
            let rmst = if x.seeds == 0 {
                "-".to_string()
            } else {
                fmt_interval(&e.restricted_mean, 0)
            };
            let ratio = match &e.ratio_to_baseline {
                _ if x.variant == r.baseline => "baseline".to_string(),
                Some(i) => fmt_interval(i, 2),
                None => "-".to_string(),
            };
            let log_rank = match &e.log_rank {
                _ if x.variant == r.baseline => "baseline".to_string(),
                Some(l) if l.p < 0.001 => format!("chi2 {}, p < 0.001", fixed(l.chi2, 2)),
                Some(l) => format!("chi2 {}, p = {}", fixed(l.chi2, 2), fixed(l.p, 3)),
                None => "-".to_string(),
            };
            s.push_str(&format!(
                "| {} | {} | {}/{} | {median} | {rmst} | {ratio} | {log_rank} |\n",
                x.variant, x.seeds, x.reached, x.seeds
            ));
        }
        s.push('\n');
    }
    s
}

/// Writes curves.csv, scores.csv, summary.csv, summary.md, figure.png and figure.svg, km.png and
/// km.svg, seeds.png, loss.png (when a run has a training loss), the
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
    super::figure::draw_km(report, &dir)?;
    super::figure::draw_aggregates(report, &dir)?;
    super::figure::draw_seeds(report, &dir)?;
    super::figure::draw_losses(report, &dir)?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::fixed;

    #[test]
    fn halves_round_away_from_zero_also_when_their_float_lies_below_them() {
        // 3/40 = 0.075, 0.055 and 0.015 lie just below their halves as floats (format! prints
        // 0.07, 0.05 and 0.01); 0.125 and 37.5 are exact halves (format!: 0.12 and 38).
        assert_eq!(fixed(3.0 / 40.0, 2), "0.08");
        assert_eq!(fixed(0.055, 2), "0.06");
        assert_eq!(fixed(0.05499999999999999, 2), "0.06");
        assert_eq!(fixed(0.015, 2), "0.02");
        assert_eq!(fixed(0.125, 2), "0.13");
        assert_eq!(fixed(37.5, 0), "38");
        assert_eq!(fixed(-0.075, 2), "-0.08");
        // Away from a half: as format! rounds.
        assert_eq!(fixed(0.0749, 2), "0.07");
        assert_eq!(fixed(393.333, 0), "393");
        assert_eq!(fixed(0.5, 2), "0.50");
    }
}
