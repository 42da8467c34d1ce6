//! A sweep's report and replays: a tiny sweep end to end (report checked against the runs' csv
//! files, every run replayed, a rerun that retrains nothing) and the report's numbers against a
//! hand computation on chosen curves.

use crate::common;

use common::*;
use panda_rl::experiment::stats::{rolling_mean, t975};
use panda_rl::store::csv::read_csv;
use std::path::Path;

/// Hand computation of the report's numbers from the runs' eval.csv files.
fn check_report_against_csvs(
    out: &Path,
    tasks: &[&str],
    variants: &[&str],
    seeds: &[u64],
    window: usize,
) {
    for t in tasks {
        check_task_report(out, t, variants, seeds, window);
    }
}

fn check_task_report(out: &Path, task: &str, variants: &[&str], seeds: &[u64], window: usize) {
    let (h, curves) = read_csv(&out.join("report/curves.csv")).unwrap();
    assert_eq!(
        h,
        ["task", "variant", "episode", "seeds", "mean", "ci_low", "ci_high"]
    );
    let (sh, summary) = read_csv(&out.join("report/summary.csv")).unwrap();
    assert_eq!(sh[3], "final_success");
    for v in variants {
        let raw: Vec<Vec<f64>> = seeds
            .iter()
            .map(|s| {
                let (_, rows) =
                    read_csv(&out.join(format!("{task}/{v}/seed{s}/eval.csv"))).unwrap();
                rows.iter().map(|r| r[2].parse().unwrap()).collect()
            })
            .collect();
        // Final success: each seed's last `window` evaluations, then the mean over seeds.
        let finals: Vec<f64> = raw
            .iter()
            .map(|xs| xs[xs.len() - window..].iter().sum::<f64>() / window as f64)
            .collect();
        let want = finals.iter().sum::<f64>() / finals.len() as f64;
        let row = summary.iter().find(|r| r[0] == task && r[1] == *v).unwrap();
        assert!(
            (row[3].parse::<f64>().unwrap() - want).abs() < 1e-12,
            "{task} {v} final"
        );
        let per_seed: Vec<Vec<(u64, f64)>> = seeds
            .iter()
            .map(|s| {
                let (_, rows) =
                    read_csv(&out.join(format!("{task}/{v}/seed{s}/eval.csv"))).unwrap();
                let xs: Vec<f64> = rows.iter().map(|r| r[2].parse().unwrap()).collect();
                rows.iter()
                    .map(|r| r[0].parse().unwrap())
                    .zip(rolling_mean(&xs, window))
                    .collect()
            })
            .collect();
        let rows: Vec<&Vec<String>> = curves
            .iter()
            .filter(|r| r[0] == task && r[1] == *v)
            .collect();
        assert_eq!(rows.len(), per_seed[0].len());
        for (i, row) in rows.iter().enumerate() {
            let vals: Vec<f64> = per_seed.iter().map(|s| s[i].1).collect();
            let n = vals.len() as f64;
            let mean = vals.iter().sum::<f64>() / n;
            let sd = (vals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let half = t975(vals.len() - 1) * sd / n.sqrt();
            assert_eq!(row[2].parse::<u64>().unwrap(), per_seed[0][i].0);
            assert_eq!(row[3], seeds.len().to_string());
            let got: Vec<f64> = row[4..7].iter().map(|x| x.parse().unwrap()).collect();
            for (g, want) in got.iter().zip([mean, mean - half, mean + half]) {
                assert!((g - want).abs() < 1e-12, "{v} row {i}: {g} vs {want}");
            }
        }
    }
}

#[test]
fn tiny_sweep_end_to_end_report_and_replay() {
    let d = scratch("tiny_sweep");
    let text = "name: tiny\nout: OUT\ntasks: [point_reach, reach_target]\nvariants:\n  random: {algorithm: random}\n  rbf_dqn: {algorithm: rbf_dqn, hyperparameters: {num_centroids: 10, value_hidden: [16], location_hidden: [16], updates_per_episode: 5, batch_size: 16, learning_starts: 16, buffer: {capacity: 5000, her: {strategy: future}}}}\nseeds: [0, 1]\nepisodes: 20\nmax_steps: 25\neval: {every: 5, episodes: 4}\nsave_episodes: {train_every: 10}\nreport: {window: 3}\n";
    let f = sweep_file(&d, text);
    let out = common::succeeds(runner().args(["sweep", "--quiet", "--jobs", "2"]).arg(&f));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("report: "), "{stdout}");
    let o = d.join("out");
    for f in [
        "curves.csv",
        "scores.csv",
        "summary.csv",
        "summary.md",
        "figure.png",
        "figure.svg",
        "seeds.png",
        "loss.png",
    ] {
        assert!(o.join("report").join(f).exists(), "missing {f}");
    }
    let tasks = ["point_reach", "reach_target"];
    check_report_against_csvs(&o, &tasks, &["random", "rbf_dqn"], &[0, 1], 3);
    let (_, scores) = read_csv(&o.join("report/scores.csv")).unwrap();
    assert_eq!(scores.len(), 8);
    let md = std::fs::read_to_string(o.join("report/summary.md")).unwrap();
    assert!(
        md.contains("95% Student-t") && md.contains("| rbf_dqn | 2 |"),
        "{md}"
    );
    for t in tasks {
        for v in ["random", "rbf_dqn"] {
            for s in [0, 1] {
                let run = o.join(format!("{t}/{v}/seed{s}"));
                let r = runner().arg("replay").arg(&run).output().unwrap();
                let text = String::from_utf8_lossy(&r.stdout);
                assert!(r.status.success(), "{text}");
                // 2 saved training episodes and 4 x 4 evaluation episodes.
                assert!(text.contains("18 of 18 episodes identical"), "{text}");
            }
        }
    }
    // Rerunning skips everything: every run is listed as finished, none retrained (their logs,
    // wall-clock column included, and status files keep their bytes).
    let runs: Vec<_> = tasks
        .iter()
        .flat_map(|t| ["random", "rbf_dqn"].map(|v| (*t, v)))
        .flat_map(|(t, v)| [0, 1].map(|s| o.join(format!("{t}/{v}/seed{s}"))))
        .collect();
    let files = |run: &Path| {
        ["train.csv", "eval.csv", "status.json", "episodes.bin"]
            .map(|f| std::fs::read(run.join(f)).unwrap())
    };
    let before: Vec<_> = runs.iter().map(|r| files(r)).collect();
    let again = runner()
        .args(["sweep", "--quiet"])
        .arg(&f)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(again.status.success(), "{stdout}");
    for run in &runs {
        let row = stdout
            .lines()
            .find(|l| l.ends_with(&run.display().to_string()))
            .unwrap_or_else(|| panic!("no row for {}: {stdout}", run.display()));
        let state = row.split_whitespace().nth(3);
        assert_eq!(state, Some("finished"), "{row}");
    }
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains(&format!("all {} runs finished", runs.len())),
        "{stderr}"
    );
    let after: Vec<_> = runs.iter().map(|r| files(r)).collect();
    assert!(before == after, "a rerun rewrote a finished run");
}

/// The report's numbers against a hand computation on chosen evaluation curves: smoothing,
/// seed intervals (Student-t, 2 degrees of freedom), episodes to threshold with censoring,
/// the ratio to the baseline only when every seed of both reached, steps/s and hours.
#[test]
fn report_matches_a_hand_computation_on_chosen_curves() {
    let d = scratch("report_by_hand");
    let f = sweep_file(
        &d,
        "name: byhand\nout: OUT\ntasks: [point_reach]\nvariants:\n  a: {algorithm: random}\n  b: {algorithm: random}\n  c: {algorithm: random}\n  d: {algorithm: random}\nseeds: 3\nepisodes: 40\nmax_steps: 10\neval: {every: 10, episodes: 5}\nreport: {threshold: 0.5, baseline: a, window: 2}\n",
    );
    assert!(runner()
        .args(["sweep", "--quiet"])
        .arg(&f)
        .status()
        .unwrap()
        .success());
    let out = d.join("out");
    let curves: [(&str, [[f64; 4]; 3]); 4] = [
        (
            "a",
            [
                [0.0, 0.6, 0.8, 1.0],
                [0.2, 1.0, 1.0, 1.0],
                [0.0, 0.0, 0.6, 1.0],
            ],
        ),
        (
            "b",
            [
                [0.0, 0.2, 0.6, 0.6],
                [0.4, 0.8, 0.8, 0.8],
                [0.0, 0.0, 0.0, 0.0],
            ],
        ),
        ("c", [[1.0; 4], [1.0; 4], [1.0; 4]]),
        (
            "d",
            [
                [1.0, 1.0, 0.2, 0.0],
                [0.0, 0.6, 0.2, 0.8],
                [0.8, 0.0, 0.8, 0.4],
            ],
        ),
    ];
    for (v, seeds) in &curves {
        for (s, xs) in seeds.iter().enumerate() {
            let mut text = String::from(
                "episode,env_steps,success_rate,mean_return,mean_length,wall_seconds\n",
            );
            for (i, x) in xs.iter().enumerate() {
                text.push_str(&format!("{},0,{x},0,10,0\n", 10 * (i + 1)));
            }
            write(
                &out.join(format!("point_reach/{v}/seed{s}/eval.csv")),
                &text,
            );
        }
    }
    common::succeeds(runner().arg("report").arg(&out));

    // Smoothed by hand (trailing mean over 2): a = [0, .3, .7, .9], [.2, .6, 1, 1],
    // [0, 0, .3, .8]; first reaches of 0.5: a 30, 20, 40; b 40, 20, never (censored at 40);
    // c 10, 10, 10; d = [1, 1, .6, .1], [0, .3, .4, .5], [.8, .4, .4, .6] reaches at 10, 40, 10.
    // Largest fall below an earlier smoothed peak: a, b and c never fall; d 0.9, 0, 0.4.
    const T2: f64 = 4.302_652_729_749_464;
    let ci = |xs: &[f64]| -> (f64, f64, f64) {
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        (m, m - T2 * sd / n.sqrt(), m + T2 * sd / n.sqrt())
    };
    let close = |got: &str, want: f64, what: &str| {
        let g: f64 = got.parse().unwrap_or_else(|_| panic!("{what}: '{got}'"));
        assert!(
            (g - want).abs() <= 1e-4 * want.abs().max(1.0),
            "{what}: {g} vs {want}"
        );
    };
    let (h, summary) = read_csv(&out.join("report/summary.csv")).unwrap();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    // (variant, final success per seed, episodes to threshold per seed, seeds reached, ratio,
    // largest fall per seed)
    type Expected<'a> = (&'a str, [f64; 3], [f64; 3], usize, Option<f64>, [f64; 3]);
    let want: [Expected; 4] = [
        (
            "a",
            [0.9, 1.0, 0.8],
            [30.0, 20.0, 40.0],
            3,
            Some(1.0),
            [0.0; 3],
        ),
        ("b", [0.6, 0.8, 0.0], [40.0, 20.0, 40.0], 2, None, [0.0; 3]),
        (
            "c",
            [1.0, 1.0, 1.0],
            [10.0, 10.0, 10.0],
            3,
            Some(10.0 / 30.0),
            [0.0; 3],
        ),
        (
            "d",
            [0.1, 0.5, 0.6],
            [10.0, 40.0, 10.0],
            3,
            Some(20.0 / 30.0),
            [0.9, 0.0, 0.4],
        ),
    ];
    for (v, finals, reach, reached, ratio, falls) in want {
        let row = summary.iter().find(|r| r[1] == v).unwrap();
        let (m, lo, hi) = ci(&finals);
        close(&row[col("final_success")], m, "final");
        if hi > lo {
            close(&row[col("final_ci_low")], lo, "final lo");
            close(&row[col("final_ci_high")], hi, "final hi");
        }
        let (m, lo, hi) = ci(&reach);
        close(&row[col("episodes_to_threshold")], m, "to threshold");
        close(&row[col("threshold_ci_low")], lo, "to threshold lo");
        close(&row[col("threshold_ci_high")], hi, "to threshold hi");
        assert_eq!(row[col("seeds_reached")], reached.to_string(), "{v}");
        match ratio {
            Some(r) => close(&row[col("ratio_to_baseline")], r, "ratio"),
            None => assert_eq!(row[col("ratio_to_baseline")], "", "{v}: ratio of censored"),
        }
        let (m, lo, hi) = ci(&falls);
        close(&row[col("largest_fall")], m, "fall");
        close(&row[col("fall_ci_low")], lo, "fall lo");
        close(&row[col("fall_ci_high")], hi, "fall hi");
        let worst = falls.iter().copied().fold(0.0, f64::max);
        close(&row[col("worst_fall")], worst, "worst fall");
        // Steps/s and hours from each seed's last train.csv row.
        let last: Vec<(f64, f64)> = (0..3)
            .map(|s| {
                let (_, rows) =
                    read_csv(&out.join(format!("point_reach/{v}/seed{s}/train.csv"))).unwrap();
                let r = rows.last().unwrap();
                (r[1].parse().unwrap(), r[8].parse().unwrap())
            })
            .collect();
        let sps = last.iter().map(|(n, w)| n / w).sum::<f64>() / 3.0;
        let hours = last.iter().map(|(_, w)| w).sum::<f64>() / 3.0 / 3600.0;
        close(&row[col("steps_per_second")], sps, "steps/s");
        let got: f64 = row[col("wall_hours")].parse().unwrap();
        assert!(
            (got - hours).abs() <= 1e-9 + 1e-9 * hours,
            "hours {got} vs {hours}"
        );
    }
    let md = std::fs::read_to_string(out.join("report/summary.md")).unwrap();
    let d_row = md.lines().find(|l| l.starts_with("| d | 3 |")).unwrap();
    assert!(d_row.contains("| 0.43 [0.00, 1.00] (0.90) |"), "{d_row}");
    // The curve of `a` at each evaluation: mean and interval of the smoothed seeds.
    let (_, rows) = read_csv(&out.join("report/curves.csv")).unwrap();
    let smoothed_a = [
        [0.0, 0.3, 0.7, 0.9],
        [0.2, 0.6, 1.0, 1.0],
        [0.0, 0.0, 0.3, 0.8],
    ];
    let a_rows: Vec<_> = rows.iter().filter(|r| r[1] == "a").collect();
    assert_eq!(a_rows.len(), 4);
    for (i, r) in a_rows.iter().enumerate() {
        assert_eq!(r[2], (10 * (i + 1)).to_string());
        assert_eq!(r[3], "3");
        let (m, lo, hi) = ci(&[smoothed_a[0][i], smoothed_a[1][i], smoothed_a[2][i]]);
        close(&r[4], m, "curve mean");
        close(&r[5], lo, "curve lo");
        close(&r[6], hi, "curve hi");
    }
}
