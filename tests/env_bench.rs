//! `runner bench env`: every study task, the env replays its own physics bit for bit, and the
//! reported overhead is the ratio of the reported rates (timings themselves are not checked).

mod common;

use common::runner;
use panda_rl::bench::env::bench_task;

const STUDY_TASKS: [&str; 5] = [
    "reach_target",
    "push_button",
    "toilet_seat_down",
    "open_drawer",
    "pick_and_lift",
];

#[test]
fn bench_env_covers_the_study_tasks_with_consistent_numbers() {
    panda_rl::mujoco::init().unwrap();
    for task in STUDY_TASKS {
        let b = bench_task(task, 0.0, 20, 3).unwrap();
        assert!(b.same_trajectory, "{task}");
        assert_eq!(b.rounds, 3, "{task}");
        let from_rates =
            b.raw_substeps_per_second / (b.env_steps_per_second * b.substeps as f64) - 1.0;
        assert!(
            (b.overhead - from_rates).abs() < 1e-9,
            "{task}: overhead {} vs rates {from_rates}",
            b.overhead
        );
    }
    let out = runner()
        .args(["bench", "env", "--seconds", "0"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    for task in STUDY_TASKS {
        let row = stdout
            .lines()
            .find(|l| l.starts_with(task))
            .unwrap_or_else(|| panic!("no row for {task}: {stdout}"));
        assert!(row.contains(" yes "), "{row}");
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
