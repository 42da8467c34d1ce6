//! A study survives its terminal: SIGHUP mid-sweep switches the local sweep to logging in
//! `<out>/sweep.log` and every run still finishes; `--detach` does the same from the start.

use crate::common;

use common::*;
use panda_rl::store::run_folder::RunState;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A sweep of random runs on point_reach with the given seeds and episodes.
fn hup_sweep_file(dir: &Path, seeds: &str, episodes: u64) -> PathBuf {
    sweep_file(
        dir,
        &format!(
            "name: hup\nout: OUT\ntasks: [point_reach]\nvariants:\n  random: {{algorithm: random}}\nseeds: {seeds}\nepisodes: {episodes}\nmax_steps: 25\neval: {{every: 50, episodes: 2}}\ncheckpoint_every: 500\nsave_episodes: {{train_every: 0, eval: false}}\n"
        ),
    )
}

/// Waits for `done` (observable state), failing after a generous bound.
fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let end = Instant::now() + Duration::from_secs(300);
    while !done() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn assert_all_done(runs: &[PathBuf], episodes: u64) {
    for r in runs {
        let s = run_status(r).unwrap_or_else(|| panic!("{} has no status", r.display()));
        assert_eq!(s.state, RunState::Done, "{}", r.display());
        assert_eq!(s.episode, episodes, "{}", r.display());
    }
}

#[test]
fn sighup_mid_sweep_keeps_it_going_and_logs_to_sweep_log() {
    let d = scratch("sweep_hangup");
    let f = hup_sweep_file(&d, "[0, 1, 2]", 600);
    let mut parent = runner()
        .args(["sweep", "--jobs", "1"])
        .arg(&f)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let runs: Vec<PathBuf> = (0..3)
        .map(|s| d.join(format!("out/point_reach/random/seed{s}")))
        .collect();
    wait_for("the first run to train", || {
        assert!(
            parent.try_wait().unwrap().is_none(),
            "sweep ended too early"
        );
        run_status(&runs[0]).is_some_and(|s| s.episode > 20)
    });
    assert!(
        run_status(&runs[2]).is_none(),
        "the last run started before the hangup"
    );
    // What a dropped SSH session does: SIGHUP, and nobody reads the terminal any more.
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(parent.id() as i32),
        nix::sys::signal::Signal::SIGHUP,
    )
    .unwrap();
    drop(parent.stdout.take());
    drop(parent.stderr.take());
    let code = parent.wait().unwrap().code();
    assert_eq!(code, Some(0), "the sweep did not finish after SIGHUP");
    assert_all_done(&runs, 600);
    let log = std::fs::read_to_string(d.join("out/sweep.log")).unwrap();
    assert!(log.contains("the terminal hung up (SIGHUP)"), "{log}");
    for r in &runs[1..] {
        assert!(log.contains(&format!("started {}", r.display())), "{log}");
    }
    assert!(log.contains("all 3 runs finished"), "{log}");
    assert!(log.contains("report: "), "{log}");
    // The final summary table, one row per run.
    assert_eq!(log.matches("point_reach        random").count(), 3, "{log}");
    assert!(d.join("out/report/summary.md").is_file());
}

#[test]
fn detach_runs_the_sweep_in_the_background_and_logs_it() {
    let d = scratch("sweep_detach");
    let f = hup_sweep_file(&d, "[0, 1]", 300);
    let out = common::succeeds(runner().args(["sweep", "--detach", "--jobs", "2"]).arg(&f));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("sweep detached: process "), "{text}");
    let log = d.join("out/sweep.log");
    assert!(text.contains(&log.display().to_string()), "{text}");
    let pid: i32 = text
        .split("process ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    // A hangup does not reach or stop it.
    wait_for("the detached sweep to start", || {
        std::fs::read_to_string(&log).is_ok_and(|l| l.contains("without a terminal"))
    });
    let _ = nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid),
        nix::sys::signal::Signal::SIGHUP,
    );
    wait_for("the detached sweep's final summary", || {
        std::fs::read_to_string(&log).is_ok_and(|l| l.contains("all 2 runs finished"))
    });
    let runs: Vec<PathBuf> = (0..2)
        .map(|s| d.join(format!("out/point_reach/random/seed{s}")))
        .collect();
    assert_all_done(&runs, 300);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("report: "), "{text}");

    let bad = runner()
        .args(["sweep", "--detach", "--backend", "slurm"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--detach is an option of the local backend"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
