//! The training run: deterministic logs, exact resume after SIGKILL, refusal of bad checkpoints.

use crate::common;

use common::*;
use panda_rl::store::checkpoint::Checkpoint;
use panda_rl::store::episodes::read_episodes;
use panda_rl::store::run_folder::{RunState, Status};
use std::path::Path;

fn spec(episodes: u64, algorithm: &str, hyper: &str) -> String {
    format!(
        "task: point_reach\nalgorithm: {algorithm}\nseed: 11\nepisodes: {episodes}\nmax_steps: 40\n\
         eval: {{every: 5, episodes: 3}}\ncheckpoint_every: 5\nsave_episodes: {{train_every: 7}}\n\
         hyperparameters: {hyper}\n"
    )
}

fn run_dir(name: &str, text: &str) -> std::path::PathBuf {
    let d = scratch(name);
    write(&d.join("run.yaml"), text);
    d
}

fn same_logs(a: &Path, b: &Path) {
    assert_same_run_output(a, b, "the two runs");
}

#[test]
fn same_seed_same_logs_and_layout() {
    let a = run_dir("same_seed_a", &spec(20, "random", "{}"));
    let b = run_dir("same_seed_b", &spec(20, "random", "{}"));
    train(&a);
    train(&b);
    same_logs(&a, &b);
    let (h, rows) = panda_rl::store::csv::read_csv(&a.join("train.csv")).unwrap();
    assert_eq!(h[0], "episode");
    assert_eq!(rows.len(), 20);
    let (_, evals) = panda_rl::store::csv::read_csv(&a.join("eval.csv")).unwrap();
    assert_eq!(evals.len(), 4);
    let eps = read_episodes(&a.join("episodes.bin")).unwrap();
    // 2 saved training episodes (7, 14) and 4 x 3 evaluation episodes.
    assert_eq!(eps.len(), 2 + 12);
    let status = Status::read(&a.join("status.json")).unwrap();
    assert_eq!(status.state, RunState::Done);
    assert_eq!(status.episode, 20);
}

#[test]
fn until_then_resume_equals_uninterrupted() {
    let full = run_dir("until_full", &spec(20, "random", "{}"));
    train(&full);
    let part = run_dir("until_part", &spec(20, "random", "{}"));
    let out = runner()
        .args(["train", "--quiet", "--until", "8"])
        .arg(&part)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stopped = Status::read(&part.join("status.json")).unwrap();
    assert_eq!(stopped.state, RunState::Stopped);
    // CPU time carries over the stop from the checkpoint: set there to 1000 s, the resumed
    // run's total starts from it.
    let ck_path = part.join("checkpoint.bin");
    let mut ck = Checkpoint::read(&ck_path).unwrap();
    let mut state: serde_json::Value = ck.get_json("run").unwrap();
    let saved = state["cpu_seconds"]
        .as_f64()
        .expect("the checkpoint holds the CPU time");
    assert!(saved <= stopped.cpu_seconds.unwrap(), "{saved} {stopped:?}");
    state["cpu_seconds"] = serde_json::json!(1000.0);
    ck.put_json("run", &state);
    std::fs::write(&ck_path, ck.to_bytes()).unwrap();
    train(&part);
    same_logs(&full, &part);
    let cpu = |d: &std::path::Path| Status::read(&d.join("status.json")).unwrap().cpu_seconds;
    let after = cpu(&part).unwrap();
    assert!((1000.0..1060.0).contains(&after), "{after}");
    assert!(cpu(&full).unwrap() > 0.0);
}

#[test]
fn sigkill_then_resume_equals_uninterrupted_random() {
    kill_and_resume_matches("kill_random", &spec(3000, "random", "{}"), 40);
}

#[test]
fn corrupt_or_truncated_checkpoint_is_refused_and_files_untouched() {
    let d = run_dir("corrupt_ckpt", &spec(10, "random", "{}"));
    let out = runner()
        .args(["train", "--quiet", "--until", "5"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let ck = d.join("checkpoint.bin");
    let bytes = std::fs::read(&ck).unwrap();
    for (label, broken) in [
        ("truncated", bytes[..bytes.len() / 2].to_vec()),
        ("flipped", {
            let mut b = bytes.clone();
            let i = b.len() / 2;
            b[i] ^= 0x40;
            b
        }),
        ("not a checkpoint", b"hello".to_vec()),
    ] {
        std::fs::write(&ck, &broken).unwrap();
        let before = snapshot(&d);
        let out = runner()
            .args(["train", "--quiet"])
            .arg(&d)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{label}: {err}");
        assert!(
            err.contains("checkpoint.bin is corrupt or truncated"),
            "{label}: {err}"
        );
        assert_eq!(before, snapshot(&d), "{label}: files changed");
    }
}

#[test]
fn bad_run_spec_is_refused_before_work() {
    let d = run_dir(
        "bad_spec",
        "task: point_reach\nalgorithm: random\nseed: 1\nepisodes: 5\nmax_steps: -3\n",
    );
    let out = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("run.yaml") && err.contains("max_steps"),
        "{err}"
    );
    assert!(!d.join("train.csv").exists());
}

#[test]
fn a_second_trainer_of_the_same_folder_is_refused() {
    let d = run_dir("busy_folder", &spec(100_000, "random", "{}"));
    let mut first = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    while Status::read(&d.join("status.json")).is_none_or(|s| s.episode < 5) {
        assert!(first.try_wait().unwrap().is_none());
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let out = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    first.kill().unwrap();
    first.wait().unwrap();
    // Busy is neither a failure (1) nor done (0).
    assert_eq!(out.status.code(), Some(4), "{err}");
    assert!(
        err.contains(&format!("is being trained by pid {} on ", first.id())),
        "{err}"
    );
}

/// A copy of the MJCF folder with a comment added to point_reach.xml (same physics, new hash).
fn changed_mjcf_copy(name: &str) -> std::path::PathBuf {
    mjcf_copy(name, |t| format!("{t}\n<!-- edited -->\n"))
}

/// A copy of the MJCF folder with point_reach.xml passed through `edit`.
fn mjcf_copy(name: &str, edit: impl Fn(&str) -> String) -> std::path::PathBuf {
    let dir = scratch(name);
    for e in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
    }
    let p = dir.join("point_reach.xml");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, edit(&text)).unwrap();
    dir
}

#[test]
fn changed_mjcf_is_refused_by_resume_and_by_replay_unless_forced() {
    let d = run_dir("changed_mjcf", &spec(10, "random", "{}"));
    let out = runner()
        .args(["train", "--quiet", "--until", "5"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let mjcf = changed_mjcf_copy("changed_mjcf_files");
    let before = std::fs::read(d.join("train.csv")).unwrap();
    let out = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .env("PANDA_RL_MJCF_DIR", &mjcf)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("MJCF files of task point_reach changed") && err.contains("point_reach.xml: "),
        "{err}"
    );
    assert_eq!(before, std::fs::read(d.join("train.csv")).unwrap());

    let out = runner()
        .arg("replay")
        .arg(&d)
        .env("PANDA_RL_MJCF_DIR", &mjcf)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("MJCF changed since the run was recorded") && err.contains("--force"),
        "{err}"
    );
    let out = common::succeeds(
        runner()
            .args(["replay", "--force"])
            .arg(&d)
            .env("PANDA_RL_MJCF_DIR", &mjcf),
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("episodes identical"));

    // Other physics (weaker velocity servos): every saved episode diverges at its first step.
    let weaker = mjcf_copy("changed_physics_files", |t| {
        assert!(t.contains(r#"kv="20""#));
        t.replace(r#"kv="20""#, r#"kv="15""#)
    });
    let out = runner()
        .args(["replay", "--force"])
        .arg(&d)
        .env("PANDA_RL_MJCF_DIR", &weaker)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    let lines: Vec<&str> = stdout.lines().filter(|l| l.starts_with('#')).collect();
    assert!(!lines.is_empty(), "{stdout}");
    for l in lines {
        assert!(l.contains("DIVERGED at step 1:"), "{l}");
    }
}
