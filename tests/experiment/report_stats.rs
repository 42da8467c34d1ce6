//! The report's aggregate statistics (rliable's definitions) against values computed by hand,
//! `runner report` on a sweep folder as the earlier code wrote it, and its exact thresholds and
//! time-to-event statistics on a folder with chosen success counts.

use crate::common;

use common::*;
use panda_rl::experiment::rliable::*;
use panda_rl::rng::stream;
use panda_rl::store::csv::read_csv;
use std::path::Path;

fn close(got: f64, want: f64, what: &str) {
    assert!((got - want).abs() < 1e-12, "{what}: {got} vs {want}");
}

/// Three tasks, four runs each; the third task's runs all score the same.
fn matrix() -> Vec<Vec<f64>> {
    vec![
        vec![0.1, 0.5, 0.9, 0.3],
        vec![1.0, 1.0, 0.0, 0.6],
        vec![0.4, 0.4, 0.4, 0.4],
    ]
}

#[test]
fn aggregates_match_hand_values() {
    let m = matrix();
    // Pooled and sorted: 0, .1, .3, .4, .4, .4, .4, .5, .6, .9, 1, 1; drop 3 at each end:
    // (.4 + .4 + .4 + .4 + .5 + .6) / 6 = .45.
    close(iqm(&m), 0.45, "iqm");
    // Task means .45, .65, .4.
    close(mean(&m), 1.5 / 3.0, "mean");
    close(median(&m), 0.45, "median");
    // Pooled mean 6 / 12.
    close(optimality_gap(&m, 1.0), 0.5, "optimality gap");
    // Scores above gamma count as gamma: 1 - (1 + .5) / 2.
    close(optimality_gap(&[vec![1.2, 0.5]], 1.0), 0.25, "clipped gap");
    // scipy's trim_mean drops floor(n / 4) values at each end: none of 3, one of 5.
    close(trimmed_mean_25(&[0.0, 0.0, 0.9]), 0.3, "trim of 3");
    close(
        trimmed_mean_25(&[5.0, 1.0, 100.0, 3.0, 2.0]),
        10.0 / 3.0,
        "trim of 5",
    );
    close(median(&[vec![0.2], vec![0.8]]), 0.5, "even median");
    // A task where every run scores the same.
    let flat = [vec![0.7; 5]];
    close(iqm(&flat), 0.7, "flat iqm");
    close(median(&flat), 0.7, "flat median");
}

#[test]
fn probability_of_improvement_counts_ties_half_and_averages_tasks() {
    let x = matrix();
    let y = vec![vec![0.3, 0.7], vec![1.0], vec![0.4, 0.4]];
    // Task 1: .1 loses twice; .5 wins, loses; .9 wins twice; .3 ties, loses: 3.5 / 8.
    close(prob_greater(&x[0], &y[0]), 3.5 / 8.0, "task 1");
    // Task 2: 1 ties twice, 0 and .6 lose: 1 / 4.
    close(prob_greater(&x[1], &y[1]), 0.25, "task 2");
    // Task 3: every pair ties.
    close(prob_greater(&x[2], &y[2]), 0.5, "task 3");
    close(
        probability_of_improvement(&x, &y),
        (3.5 / 8.0 + 0.25 + 0.5) / 3.0,
        "average",
    );
    let mut rng = stream(0, "test", 0);
    let sure = bootstrap_pair(
        &[vec![1.0, 0.9]],
        &[vec![0.0, 0.2]],
        500,
        &mut rng,
        probability_of_improvement,
    );
    assert_eq!((sure.point, sure.lo, sure.hi), (1.0, 1.0, 1.0));
}

#[test]
fn profiles_count_runs_strictly_above_tau() {
    let m = matrix();
    let p = profile(&m, &[0.0, 0.4, 0.95, 1.0]);
    // tau 0: 4/4, 3/4 (the 0 is not above), 4/4.
    close(p[0], (1.0 + 0.75 + 1.0) / 3.0, "tau 0");
    // tau .4: .5 and .9; 1, 1 and .6; none of the flat task.
    close(p[1], (0.5 + 0.75 + 0.0) / 3.0, "tau .4");
    close(p[2], (0.0 + 0.5 + 0.0) / 3.0, "tau .95");
    close(p[3], 0.0, "tau 1");
    assert_eq!(default_taus().len(), 101);
    assert_eq!(default_taus()[100], 1.0);
}

#[test]
fn stratified_bootstrap_resamples_runs_within_tasks_only() {
    // Task 1 [0, 0, 0, 1]: its resampled mean is 0 with probability (3/4)^4 = .32 and at least
    // .75 with probability 13/256 = .051, but 1 only with 1/256 = .004; task 2 never changes.
    // So the mean over tasks, (m1 + 1) / 2, has 2.5% and 97.5% percentiles .5 and .875
    // (resampling tasks too would reach 0 and 1).
    let m = [vec![0.0, 0.0, 0.0, 1.0], vec![1.0; 4]];
    let mut rng = stream(3, "test", 0);
    let i = bootstrap(&m, 20_000, &mut rng, |m| vec![mean(m)]);
    assert_eq!(i.len(), 1);
    close(i[0].point, 0.625, "point");
    close(i[0].lo, 0.5, "lo");
    close(i[0].hi, 0.875, "hi");
    // A task whose runs all score the same has a zero-width interval.
    let flat = [vec![0.4; 3]];
    let i = bootstrap(&flat, 1000, &mut rng, aggregates);
    for (k, x) in i.iter().enumerate() {
        let want = if k == 3 { 0.6 } else { 0.4 };
        assert!(
            (x.point - want).abs() < 1e-12
                && (x.lo - want).abs() < 1e-12
                && (x.hi - want).abs() < 1e-12,
            "{k}: {x:?}"
        );
    }
    // Same seed, same intervals; another seed, other draws.
    let draw = |seed| bootstrap(&matrix(), 300, &mut stream(seed, "t", 0), aggregates);
    assert_eq!(draw(1), draw(1));
    assert_ne!(draw(1), draw(2));
    for x in draw(1) {
        assert!(x.lo <= x.point + 1e-12 && x.point <= x.hi + 1e-12, "{x:?}");
    }
}

fn eval_csv(scores: &[(u64, f64)]) -> String {
    let mut s =
        String::from("episode,env_steps,success_rate,mean_return,mean_length,wall_seconds\n");
    for (e, x) in scores {
        s.push_str(&format!("{e},0,{x},0,10,0\n"));
    }
    s
}

fn train_csv(last: u64) -> String {
    let mut s = String::from("episode,env_steps,wall_seconds\n");
    for e in 1..=last {
        s.push_str(&format!("{e},{},{}\n", 10 * e, e as f64 * 0.5));
    }
    s
}

/// A sweep folder as the code before the aggregate statistics wrote it: sweep.yaml without
/// report.resamples, run folders with eval.csv and train.csv. Variant b has no reach_target
/// runs yet and its point_reach seed 2 is unfinished.
fn old_folder(d: &Path) -> std::path::PathBuf {
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    write(
        &out.join("sweep.yaml"),
        "name: old\nout: out\ntasks: [point_reach, reach_target]\nvariants:\n  a: {algorithm: random}\n  b: {algorithm: random}\nseeds: 3\nepisodes: 30\nmax_steps: 10\neval: {every: 10, episodes: 10}\nreport: {threshold: 0.5, baseline: a, window: 2}\n",
    );
    // (task, variant, seed, final score, finished)
    let runs: [(&str, &str, u64, f64, bool); 9] = [
        ("point_reach", "a", 0, 0.1, true),
        ("point_reach", "a", 1, 0.5, true),
        ("point_reach", "a", 2, 0.9, true),
        ("reach_target", "a", 0, 0.4, true),
        ("reach_target", "a", 1, 0.4, true),
        ("reach_target", "a", 2, 0.4, true),
        ("point_reach", "b", 0, 0.3, true),
        ("point_reach", "b", 1, 0.7, true),
        ("point_reach", "b", 2, 0.9, false),
    ];
    for (task, v, seed, x, finished) in runs {
        let dir = out.join(format!("{task}/{v}/seed{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        // Window 2: the final score is the mean of the last two evaluations.
        let evals: Vec<(u64, f64)> = if finished {
            vec![(10, 0.0), (20, x), (30, x)]
        } else {
            vec![(10, 0.0), (20, x)]
        };
        write(&dir.join("eval.csv"), &eval_csv(&evals));
        write(
            &dir.join("train.csv"),
            &train_csv(if finished { 30 } else { 25 }),
        );
    }
    out
}

fn rows(path: &Path) -> Vec<Vec<String>> {
    read_csv(path).unwrap().1
}

fn num(s: &str) -> f64 {
    s.parse().unwrap_or_else(|_| panic!("not a number: '{s}'"))
}

#[test]
fn report_on_an_old_partial_folder_has_hand_checked_aggregates_and_dashes() {
    let d = scratch("report_stats_old");
    let out = old_folder(&d);
    common::succeeds(
        runner()
            .args(["report", "--resamples", "400", "--bootstrap-seed", "7"])
            .arg(&out),
    );
    let dir = out.join("report");
    for f in [
        "summary.md",
        "summary.csv",
        "curves.csv",
        "scores.csv",
        "figure.png",
        "rliable.csv",
        "profiles.csv",
        "iqm_curves.csv",
        "profiles.png",
        "iqm_curves.png",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let stats = rows(&dir.join("rliable.csv"));
    let get = |v: &str, stat: &str| -> Vec<String> {
        stats
            .iter()
            .find(|r| r[0] == v && r[1] == stat)
            .unwrap_or_else(|| panic!("no {v} {stat}"))
            .clone()
    };
    // a: finals .1, .5, .9 and .4 x 3. Pooled sorted .1 .4 .4 .4 .5 .9, one dropped at each
    // end: IQM 1.7 / 4. Task means .5 and .4.
    let want_a = [
        ("iqm", 0.425),
        ("mean", 0.45),
        ("median", 0.45),
        ("optimality_gap", 0.55),
    ];
    for (stat, want) in want_a {
        let r = get("a", stat);
        assert_eq!(&r[2..4], ["2", "6"], "{stat}");
        assert!((num(&r[4]) - want).abs() < 1e-12, "a {stat}: {}", r[4]);
        assert!(num(&r[5]) <= want + 1e-12 && want <= num(&r[6]) + 1e-12);
        assert_eq!(&r[7..9], ["400", "7"]);
    }
    // b: only its two finished point_reach runs, .3 and .7 (3 runs: no trimming).
    for (stat, want) in [("iqm", 0.5), ("mean", 0.5), ("optimality_gap", 0.5)] {
        let r = get("b", stat);
        assert_eq!(&r[2..4], ["1", "2"], "{stat}");
        assert!((num(&r[4]) - want).abs() < 1e-12, "b {stat}: {}", r[4]);
    }
    // P(b > a) on point_reach: .3 beats .1; .7 beats .1 and .5: 3 of 6 pairs.
    let r = get("b", "probability_of_improvement_over_a");
    assert_eq!(&r[2..4], ["1", "2"]);
    assert!((num(&r[4]) - 0.5).abs() < 1e-12, "{}", r[4]);
    assert!(!stats
        .iter()
        .any(|r| r[0] == "a" && r[1].starts_with("probability")));

    // Profiles of a at tau .4: point_reach 2 of 3 above, reach_target none.
    let prof = rows(&dir.join("profiles.csv"));
    let p = prof.iter().find(|r| r[0] == "a" && r[1] == "0.4").unwrap();
    assert!((num(&p[2]) - 1.0 / 3.0).abs() < 1e-12, "{p:?}");

    // IQM curves: a's last point is the IQM of the finals; b loses its unfinished seed at 30.
    let curves = rows(&dir.join("iqm_curves.csv"));
    let a30 = curves.iter().find(|r| r[0] == "a" && r[1] == "30").unwrap();
    assert_eq!(&a30[2..4], ["6", "2"]);
    assert!((num(&a30[4]) - 0.425).abs() < 1e-12);
    // b at 20: smoothed (0 + x) / 2 for x = .3, .7, .9: IQM of three = their mean.
    let b20 = curves.iter().find(|r| r[0] == "b" && r[1] == "20").unwrap();
    assert_eq!(&b20[2..4], ["3", "1"]);
    assert!((num(&b20[4]) - (0.15 + 0.35 + 0.45) / 3.0).abs() < 1e-12);
    let b30 = curves.iter().find(|r| r[0] == "b" && r[1] == "30").unwrap();
    assert_eq!(b30[2], "2");

    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(!md.contains("NaN"), "{md}");
    // b has no reach_target run: dashes, not NaN.
    assert!(md.contains("| b | 0 | - | - | 0/0 | - | - | - |"), "{md}");
    assert!(md.contains("| b | 1/2 | 2 | 0.50"), "{md}");
    assert!(
        md.contains("- b: 3 from episode 10, 2 from episode 30"),
        "{md}"
    );
    assert!(md.contains("400 resamples, seed 7"), "{md}");

    // Same folder, same flags: the same bytes; the sweep file's defaults otherwise.
    let first = std::fs::read(dir.join("rliable.csv")).unwrap();
    assert!(runner()
        .args(["report", "--resamples", "400", "--bootstrap-seed", "7"])
        .arg(&out)
        .status()
        .unwrap()
        .success());
    assert_eq!(std::fs::read(dir.join("rliable.csv")).unwrap(), first);
    assert!(runner().arg("report").arg(&out).status().unwrap().success());
    let default = rows(&dir.join("rliable.csv"));
    assert_eq!(&default[0][7..9], ["10000", "0"]);

    let bad = runner()
        .args(["report", "--resamples", "0"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--resamples: must be between 1 and"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

#[test]
fn sweep_file_sets_resamples_and_rejects_bad_ones() {
    let d = scratch("report_stats_spec");
    let out = old_folder(&d);
    let text = std::fs::read_to_string(out.join("sweep.yaml")).unwrap();
    write(
        &out.join("sweep.yaml"),
        &text.replace(
            "window: 2}",
            "window: 2, resamples: 250, bootstrap_seed: 3}",
        ),
    );
    assert!(runner().arg("report").arg(&out).status().unwrap().success());
    let r = rows(&out.join("report/rliable.csv"));
    assert_eq!(&r[0][7..9], ["250", "3"]);
    write(
        &out.join("sweep.yaml"),
        &text.replace("window: 2}", "window: 2, resamples: 0}"),
    );
    let bad = runner().arg("report").arg(&out).output().unwrap();
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert!(
        e.contains("sweep.yaml: report.resamples: must be between 1 and 1000000"),
        "{e}"
    );
}

/// Success counts (of 10 per evaluation, every 10 episodes, window 5, threshold 0.8) and where
/// each first reaches 0.8: 40 of 50 at 50 exactly (the float mean of its rates is
/// 0.7999999999999999), or a hair below (39 of 50) and never.
const EXACT: [u64; 6] = [7, 6, 8, 10, 9, 9];
const BELOW: [u64; 6] = [7, 6, 8, 10, 8, 7];

fn counts_folder(d: &Path) -> std::path::PathBuf {
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    write(
        &out.join("sweep.yaml"),
        "name: tte\nout: out\ntasks: [point_reach]\nvariants:\n  a: {algorithm: random}\n  b: {algorithm: random}\n  c: {algorithm: random}\nseeds: 4\nepisodes: 60\nmax_steps: 10\neval: {every: 10, episodes: 10}\nreport: {threshold: 0.8, baseline: a, window: 5, resamples: 500, bootstrap_seed: 1}\n",
    );
    // a reaches 0.8 at 10, 30 (5, 15 and 25 of 10, 20, 30), 50 (EXACT) and never (BELOW);
    // b at 20 (16 of 20), 50 (EXACT) and twice never.
    let runs: [(&str, u64, [u64; 6]); 8] = [
        ("a", 0, [10; 6]),
        ("a", 1, [5, 10, 10, 10, 10, 10]),
        ("a", 2, EXACT),
        ("a", 3, BELOW),
        ("b", 0, [6, 10, 10, 10, 10, 10]),
        ("b", 1, EXACT),
        ("b", 2, [0; 6]),
        ("b", 3, BELOW),
    ];
    for (v, seed, counts) in runs {
        let dir = out.join(format!("point_reach/{v}/seed{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        let evals: Vec<(u64, f64)> = (1..=6)
            .zip(counts)
            .map(|(i, k)| (10 * i, k as f64 / 10.0))
            .collect();
        write(&dir.join("eval.csv"), &eval_csv(&evals));
        write(&dir.join("train.csv"), &train_csv(60));
    }
    // c's only run logged a rate that is no count of 10 episodes.
    let dir = out.join("point_reach/c/seed0");
    std::fs::create_dir_all(&dir).unwrap();
    write(&dir.join("eval.csv"), &eval_csv(&[(10, 0.25)]));
    write(&dir.join("train.csv"), &train_csv(60));
    out
}

#[test]
fn report_thresholds_are_exact_and_unreached_seeds_are_censored() {
    let d = scratch("report_stats_counts");
    let out = counts_folder(&d);
    common::succeeds(runner().arg("report").arg(&out));
    let dir = out.join("report");
    for f in ["km.png", "km.svg"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    // km.svg's legend entries sit right of the plot's last x tick (episode 60), not over it.
    let svg = std::fs::read_to_string(dir.join("km.svg")).unwrap();
    let texts: Vec<(f64, String)> = svg
        .split("<text x=\"")
        .skip(1)
        .map(|t| {
            let x: f64 = t[..t.find('"').unwrap()].parse().unwrap();
            let body = &t[t.find('>').unwrap() + 1..t.find("</text>").unwrap()];
            (x, body.trim().to_string())
        })
        .collect();
    let last_tick = texts
        .iter()
        .filter(|(_, t)| t == "60")
        .map(|(x, _)| *x)
        .fold(f64::NAN, f64::max);
    let legend: Vec<f64> = texts
        .iter()
        .filter(|(_, t)| t.starts_with("a (") || t.starts_with("b ("))
        .map(|(x, _)| *x)
        .collect();
    assert_eq!(legend.len(), 2, "{texts:?}");
    assert!(
        legend.iter().all(|&x| x > last_tick),
        "legend at {legend:?}, last tick at {last_tick}"
    );
    let (h, summary) = read_csv(&dir.join("summary.csv")).unwrap();
    // The old columns keep their place; the new ones follow.
    assert_eq!(h[17], "worst_fall");
    assert_eq!(h.len(), 30);
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let row = |v: &str| summary.iter().find(|r| r[1] == v).unwrap().clone();
    let (a, b) = (row("a"), row("b"));
    // Unreached seeds counted at 60: a (10 + 30 + 50 + 60) / 4, b (20 + 50 + 60 + 60) / 4.
    // With the float comparison EXACT would have counted at 60: 40 and 50.
    assert_eq!(a[col("episodes_to_threshold")], "37.5");
    assert_eq!(b[col("episodes_to_threshold")], "47.5");
    assert_eq!(
        (&*a[col("seeds_reached")], &*b[col("seeds_reached")]),
        ("3", "2")
    );
    // EXACT and BELOW fall from 0.7 to 0.65 (13 of 20): 1/20 exactly, rounded once.
    assert_eq!(a[col("worst_fall")], "0.05");
    // Kaplan-Meier, a: S = 3/4 at 10 (4 at risk), 1/2 at 30 (3), 1/4 at 50 (2); median 30. Its
    // interval: the log-log band's lower edge at 10 is 0.75^exp(1.96 * sqrt(1/12) / 0.287682)
    // = 0.1279 <= 0.5; the upper edges 0.9605, 0.8449 (at 30: sqrt(1/4) / ln 2 = 0.721348,
    // 0.5^exp(-1.413811)) and 0.6653 (at 50) stay above 0.5: no upper end.
    // b: S = 3/4 at 20, 1/2 at 50: median 50 [20, none].
    let median = |r: &[String]| {
        [
            "km_median_to_threshold",
            "km_median_ci_low",
            "km_median_ci_high",
        ]
        .map(|c| r[col(c)].clone())
    };
    assert_eq!(median(&a), ["30", "10", ""]);
    assert_eq!(median(&b), ["50", "20", ""]);
    // Restricted means to tau = 60: a 10 + 0.75 * 20 + 0.5 * 20 + 0.25 * 10 = 37.5, b 20 + 0.75
    // * 30 + 0.5 * 10 = 47.5 (every censored seed was seen to 60: the means above).
    assert_eq!(a[col("restricted_mean_to_threshold")], "37.5");
    assert_eq!(b[col("restricted_mean_to_threshold")], "47.5");
    assert_eq!(a[col("restricted_mean_tau")], "60");
    for r in [&a, &b] {
        let (p, lo, hi) = (
            num(&r[col("restricted_mean_to_threshold")]),
            num(&r[col("restricted_mean_ci_low")]),
            num(&r[col("restricted_mean_ci_high")]),
        );
        assert!(
            10.0 <= lo && lo < p && p < hi && hi <= 60.0,
            "{lo} {p} {hi}"
        );
    }
    assert_eq!(a[col("restricted_mean_ratio_to_baseline")], "");
    assert!((num(&b[col("restricted_mean_ratio_to_baseline")]) - 47.5 / 37.5).abs() < 1e-12);
    // Log-rank of b against a over the event times 10, 20, 30, 50: (n_b, n_a, d, d_b) = (4, 4,
    // 1, 0), (4, 3, 1, 1), (3, 3, 1, 0), (3, 2, 2, 1). E_b = 1/2 + 4/7 + 1/2 + 6/5, O_b = 2,
    // O - E = -27/35; V = 1/4 + 12/49 + 1/4 + 9/25 = 2707/2450; chi2 = 1458/2707.
    assert_eq!(a[col("logrank_chi2")], "");
    assert!((num(&b[col("logrank_chi2")]) - 1458.0 / 2707.0).abs() < 1e-12);
    // p = erfc(sqrt(chi2 / 2)) (Python: math.erfc(math.sqrt(729 / 2707))).
    assert!((num(&b[col("logrank_p")]) - 0.463_012_008_276_302_2).abs() < 1e-12);
    // c's only run is left out with its reason: no data.
    let c = row("c");
    assert_eq!(
        (&*c[col("seeds")], &*c[col("km_median_to_threshold")]),
        ("0", "")
    );
    assert_eq!(c[col("restricted_mean_tau")], "");

    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(!md.contains("NaN"), "{md}");
    assert!(
        md.contains("| mean episodes to 0.8 (unreached seeds counted at their last evaluation) |"),
        "{md}"
    );
    assert!(md.contains("## Episodes to 0.8 as a time to event"), "{md}");
    assert!(
        md.contains("restricted mean episodes to 0.8 (tau 60)"),
        "{md}"
    );
    assert!(
        md.contains("| a | 4 | 3/4 | 30 [10, not reached] | 38 ["),
        "{md}"
    );
    assert!(
        md.contains("| b | 4 | 2/4 | 50 [20, not reached] |"),
        "{md}"
    );
    assert!(md.contains("| chi2 0.54, p = 0.463 |"), "{md}");
    assert!(md.contains("| c | 0 | 0/0 | - | - | - | - |"), "{md}");
    assert!(
        md.contains(
            "success_rate '0.25' is not a whole number of successes out of eval.episodes = 10"
        ),
        "{md}"
    );
    // Seeded: the same folder gives the same bytes.
    let first = std::fs::read(dir.join("summary.csv")).unwrap();
    common::succeeds(runner().arg("report").arg(&out));
    assert_eq!(std::fs::read(dir.join("summary.csv")).unwrap(), first);
}
