//! The Slurm backend without a cluster: emitted scripts, the per-task entry point, bad input.

use crate::common;

use common::*;
use panda_rl::store::run_folder::{RunState, Status};
use std::path::{Path, PathBuf};

const SWEEP: &str = "name: cli check\nout: out\ntasks: [point_reach]\n\
    variants:\n  a: {algorithm: random}\n  b: {algorithm: random}\n\
    seeds: [3, 8]\nepisodes: 12\nmax_steps: 30\neval: {every: 4, episodes: 2}\n\
    checkpoint_every: 4\nsave_episodes: {train_every: 5}\n";

fn setup(name: &str) -> PathBuf {
    let d = scratch(name);
    write(&d.join("sweep.yaml"), SWEEP);
    d
}

fn run_in(dir: &Path, args: &[&str]) -> std::process::Output {
    runner().current_dir(dir).args(args).output().unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn array_line(script: &Path) -> String {
    std::fs::read_to_string(script)
        .unwrap()
        .lines()
        .find(|l| l.starts_with("#SBATCH --array="))
        .unwrap()
        .to_string()
}

#[test]
fn emit_only_lists_unfinished_runs_and_tasks_map_indices_to_runs() {
    let d = setup("slurm_emit");
    let emit = || {
        run_in(
            &d,
            &["sweep", "sweep.yaml", "--backend", "slurm", "--emit-only"],
        )
    };
    let o = emit();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let script = d.join("out/slurm/array.sbatch");
    assert_eq!(array_line(&script), "#SBATCH --array=0-3");
    assert!(text(&o.stdout).contains("4 runs, 0 finished, 0 queued or running, 4 in this array"));
    // Emitting submits nothing, so no job is recorded.
    assert!(!d.join("out/slurm/submissions.jsonl").exists());
    let body = std::fs::read_to_string(&script).unwrap();
    let want = format!(
        "#SBATCH --output={}/out/slurm/logs/%x_%A_%a.out",
        d.display()
    );
    assert!(body.lines().any(|l| l == want), "{body}");
    assert!(body.contains("#SBATCH --job-name=cli_check\n"));

    // Grid order is task x variant x seed: index 1 is variant a, seed 8.
    let sweep_copy = d.join("out/sweep.yaml");
    let sweep_copy = sweep_copy.to_str().unwrap();
    let o = run_in(&d, &["sweep-task", sweep_copy, "--index", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let run1 = d.join("out/point_reach/a/seed8");
    let s = Status::read(&run1.join("status.json")).unwrap();
    assert_eq!((s.state, s.episode), (RunState::Done, 12));
    let log = std::fs::read_to_string(run1.join("train.log")).unwrap();
    assert!(
        log.contains("array index 1 -> point_reach a seed 8") && log.contains("done:"),
        "{log}"
    );
    // The same run trained by `runner train` gives the same logs.
    let alone = scratch("slurm_emit_alone");
    std::fs::copy(run1.join("run.yaml"), alone.join("run.yaml")).unwrap();
    train(&alone);
    for f in ["train.csv", "eval.csv"] {
        assert_eq!(
            csv_without_wall_clock(&run1.join(f)),
            csv_without_wall_clock(&alone.join(f))
        );
    }
    assert_eq!(
        std::fs::read(run1.join("episodes.bin")).unwrap(),
        std::fs::read(alone.join("episodes.bin")).unwrap()
    );

    // A finished run is left out of the next array, and a task for it does nothing.
    let o = emit();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(array_line(&script), "#SBATCH --array=0,2-3");
    let before = std::fs::read(run1.join("train.csv")).unwrap();
    let o = run_in(&d, &["sweep-task", sweep_copy, "--index", "1"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(text(&o.stderr).contains("is finished already"));
    assert_eq!(before, std::fs::read(run1.join("train.csv")).unwrap());

    // A run folder locked by another process (a live task on another node) is left to it
    // with exit code 4 (Slurm then shows FAILED, not COMPLETED), naming the holder; `sweep
    // status` shows who holds it.
    let run2 = d.join("out/point_reach/b/seed3");
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    let lock = format!(
        r#"{{"host":"node7","boot_id":"b","pid":1234,"start_ticks":null,"slurm_job":"78","slurm_task":"77_2","slurm_restart":0,"token":"t","heartbeat":{now},"stale_seconds":600.0}}"#
    );
    write(&run2.join("train.lock"), &lock);
    let o = run_in(&d, &["sweep-task", sweep_copy, "--index", "2"]);
    assert_eq!(o.status.code(), Some(4), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains(
            "is being trained by another process (slurm task 77_2 (job 78), pid 1234 on node7, heartbeat "
        ),
        "{}",
        text(&o.stderr)
    );
    assert!(!run2.join("status.json").exists());
    let o = run_in(&d, &["sweep", "status", "out"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout)
            .contains("#2 busy: held by slurm task 77_2 (job 78), pid 1234 on node7, heartbeat "),
        "{}",
        text(&o.stdout)
    );
    std::fs::remove_file(run2.join("train.lock")).unwrap();

    // Indices outside the grid and a changed sweep file are refused before any work.
    let o = run_in(&d, &["sweep-task", sweep_copy, "--index", "4"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("array index 4 is outside the grid")
            && text(&o.stderr).contains("indices 0 to 3"),
        "{}",
        text(&o.stderr)
    );
    let o = run_in(
        &d,
        &[
            "sweep-task",
            sweep_copy,
            "--index",
            "0",
            "--digest",
            "0123456789abcdef",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("changed since this array was submitted"),
        "{}",
        text(&o.stderr)
    );
    assert!(!d.join("out/point_reach/a/seed3/status.json").exists());

    // Submissions made for another version of the sweep file are not joined with its grid.
    write(
        &d.join("out/slurm/submissions.jsonl"),
        "{\"job_id\":\"7\",\"indices\":[0,1],\"sweep_digest\":\"0000000000000000\",\"submitted\":0}\n",
    );
    let o = run_in(&d, &["sweep", "status", "out"]);
    let table = text(&o.stdout);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        table.contains("4 runs: 1 done, 3 new")
            && table.contains("1 earlier submission(s) were made for another version")
            && !table.contains("7_0"),
        "{table}"
    );
}

#[test]
fn no_sbatch_on_path_is_a_clear_error_and_writes_nothing() {
    let d = setup("slurm_no_sbatch");
    let empty = d.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let o = runner()
        .current_dir(&d)
        .env("PATH", &empty)
        .args(["sweep", "sweep.yaml", "--backend", "slurm"])
        .output()
        .unwrap();
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("sbatch not found on PATH") && err.contains("--emit-only"),
        "{err}"
    );
    assert!(!d.join("out").exists(), "the sweep folder was created");
}

#[test]
fn backend_options_are_checked_before_anything_is_written() {
    let d = setup("slurm_bad_options");
    for (args, want) in [
        (
            vec!["--partition", "short"],
            "--partition is an option of the Slurm backend: add --backend slurm",
        ),
        (
            vec!["--backend", "slurm", "--jobs", "2"],
            "--jobs is an option of the local backend",
        ),
        (
            vec!["--backend", "slurm", "--emit-only", "--time", "3"],
            "--warn-seconds: the warning 300 s before the time limit",
        ),
        (
            vec!["--backend", "slurm", "--emit-only", "--time", "3h"],
            "--time: '3h' is not a Slurm time limit",
        ),
        (
            vec![
                "--backend",
                "slurm",
                "--emit-only",
                "--sbatch-line=--array=0-9",
            ],
            "runner sets this option itself",
        ),
    ] {
        let mut all = vec!["sweep", "sweep.yaml"];
        all.extend(args.iter());
        let o = run_in(&d, &all);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!d.join("out").exists(), "{args:?} wrote the sweep folder");
    }
}
