//! Run-folder reliability: transient errors never delete a run, logs without a checkpoint are
//! not silently wiped.

mod common;

use common::*;
use std::path::Path;

fn spec(episodes: u64) -> String {
    format!(
        "task: point_reach\nalgorithm: random\nseed: 5\nepisodes: {episodes}\nmax_steps: 30\n\
         eval: {{every: 5, episodes: 2}}\ncheckpoint_every: 5\nsave_episodes: {{train_every: 3}}\n\
         hyperparameters: {{}}\n"
    )
}

/// Every file of a folder with its bytes (symlinks as their target), sorted.
fn snapshot(d: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap())
        .map(|e| {
            let p = e.path();
            let bytes = match std::fs::read_link(&p) {
                Ok(t) => t.to_string_lossy().as_bytes().to_vec(),
                Err(_) => std::fs::read(&p).unwrap(),
            };
            (e.file_name().to_string_lossy().into_owned(), bytes)
        })
        .collect();
    v.sort();
    v
}

fn until(d: &Path, n: u64) {
    let out = runner()
        .args(["train", "--quiet", "--until", &n.to_string()])
        .arg(d)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn train_err(d: &Path) -> (Option<i32>, String) {
    let out = runner().args(["train", "--quiet"]).arg(d).output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A file that cannot be read for a reason other than "not found" (a symlink loop gives ELOOP,
/// standing in for EIO or ESTALE): the run fails with the reason and changes nothing.
#[test]
fn an_unreadable_checkpoint_or_versions_file_fails_the_run_and_touches_nothing() {
    for name in ["checkpoint.bin", "versions.json", "episodes.bin"] {
        let d = scratch(&format!("unreadable_{}", name.replace('.', "_")));
        write(&d.join("run.yaml"), &spec(20));
        until(&d, 10);
        let p = d.join(name);
        std::fs::remove_file(&p).unwrap();
        std::os::unix::fs::symlink(name, &p).unwrap();
        let before = snapshot(&d);
        let (code, err) = train_err(&d);
        assert_eq!(code, Some(1), "{name}: {err}");
        assert!(
            err.contains(name) && err.contains("symbolic links"),
            "{name}: {err}"
        );
        assert_eq!(before, snapshot(&d), "{name}: the run folder changed");
    }
}

#[test]
fn logs_without_a_checkpoint_are_refused_unless_restart() {
    let full = scratch("restart_full");
    write(&full.join("run.yaml"), &spec(20));
    train(&full);
    let d = scratch("restart_missing_ckpt");
    write(&d.join("run.yaml"), &spec(20));
    until(&d, 10);
    std::fs::remove_file(d.join("checkpoint.bin")).unwrap();
    let before = snapshot(&d);
    let (code, err) = train_err(&d);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("has no checkpoint.bin but holds train.csv, eval.csv, episodes.bin")
            && err.contains("--restart"),
        "{err}"
    );
    assert_eq!(before, snapshot(&d));
    let out = runner()
        .args(["train", "--quiet", "--restart"])
        .arg(&d)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["train.csv", "eval.csv"] {
        assert_eq!(
            csv_without_wall_clock(&full.join(f)),
            csv_without_wall_clock(&d.join(f)),
            "{f}"
        );
    }
    assert_eq!(
        std::fs::read(full.join("episodes.bin")).unwrap(),
        std::fs::read(d.join("episodes.bin")).unwrap()
    );
}
