//! `runner bench env`: every study task, the env replays its own physics bit for bit, and each
//! row's verdict is the overhead bound applied to the overhead it prints (timings themselves are
//! not checked).

use crate::common;

use common::runner;
use panda_rl::bench::env::{bench_task, MAX_OVERHEAD};
use panda_rl::env::tasks;

/// The registered tasks that are not debug tasks: what `runner bench env` covers by default.
fn study_tasks() -> Vec<&'static str> {
    tasks::NAMES
        .iter()
        .copied()
        .filter(|t| !tasks::info(t).unwrap().debug)
        .collect()
}

#[test]
fn bench_env_covers_the_study_tasks_with_consistent_numbers() {
    panda_rl::mujoco::init().unwrap();
    let study = study_tasks();
    for &task in &study {
        let b = bench_task(task, 0.0, 20, 3).unwrap();
        assert!(b.same_trajectory, "{task}");
        assert_eq!(b.rounds, 3, "{task}");
        assert!(
            b.overhead.is_finite() && b.median_step_overhead.is_finite(),
            "{task}"
        );
    }
    let out = runner()
        .args(["bench", "env", "--seconds", "0"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    let bound = 100.0 * MAX_OVERHEAD;
    for task in &study {
        let row = stdout
            .lines()
            .find(|l| l.starts_with(task))
            .unwrap_or_else(|| panic!("no row for {task}: {stdout}"));
        assert!(row.contains(" yes "), "{row}");
        // The overhead column (percent, 2 decimals) decides the verdict against the bound.
        let cols: Vec<&str> = row.split_whitespace().collect();
        let overhead: f64 = cols[4].trim_end_matches('%').parse().unwrap();
        let verdict = if row.ends_with(&format!("ok (<= {bound}%)")) {
            true
        } else {
            assert!(row.ends_with(&format!("OVER {bound}%")), "{row}");
            false
        };
        if (overhead - bound).abs() > 0.005 {
            assert_eq!(verdict, overhead <= bound, "{row}");
        }
    }
    assert!(!stdout.contains("point_reach"), "{stdout}");
}

/// `runner bench env --resets N`: one row per task with N resets and its retry counts.
#[test]
fn bench_env_resets_reports_rates_and_retries() {
    let out = runner()
        .args(["bench", "env", "--resets", "30", "--task", "reach_target"])
        .args(["--task", "pick_and_lift"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.lines().next().unwrap().contains("resets/s"),
        "{stdout}"
    );
    for task in ["reach_target", "pick_and_lift"] {
        let row = stdout
            .lines()
            .find(|l| l.starts_with(task))
            .unwrap_or_else(|| panic!("no row for {task}: {stdout}"));
        let cols: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cols[1], "30", "{row}");
        assert!(cols[2].parse::<f64>().unwrap() > 0.0, "{row}");
        assert_eq!(cols[3], "0", "{row}");
        assert!(row.contains("0..29"), "{row}");
    }
    let bad = runner()
        .args(["bench", "env", "--resets", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--resets must be at least 1"));
}
