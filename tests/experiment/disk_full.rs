//! A full disk (a tmpfs of a few hundred KB, mounted by the test: needs root, as
//! scripts/test.sh does): the run fails with the reason recorded, no temporary file is left,
//! its logs keep only whole rows and records, it resumes exactly once there is space, and the
//! sweep's status and report still cover every other run.

use crate::common;

use common::*;
use panda_rl::store::run_folder::{RunState, Status};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A tmpfs mounted for the test's lifetime.
struct Mount(PathBuf);

impl Mount {
    fn new(name: &str, size: &str) -> Mount {
        let d = scratch(name);
        let st = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&d)
            .status()
            .unwrap();
        assert!(
            st.success(),
            "mounting a tmpfs needs root (scripts/test.sh runs as root)"
        );
        Mount(d)
    }

    fn resize(&self, size: &str) {
        let st = Command::new("mount")
            .args(["-o", &format!("remount,size={size}")])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(st.success());
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn tmp_files(d: &Path) -> Vec<String> {
    std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp") || n.contains(".new"))
        .collect()
}

fn whole_rows(p: &Path) {
    let text = std::fs::read_to_string(p).unwrap();
    assert!(text.ends_with('\n'), "{} ends in a torn row", p.display());
    panda_rl::store::csv::read_csv(p).unwrap();
}

const SPEC: &str =
    "task: point_reach\nalgorithm: random\nseed: 2\nepisodes: 100000\nmax_steps: 30\n\
    eval: {every: 5, episodes: 2}\ncheckpoint_every: 5\nsave_episodes: {train_every: 1}\n\
    hyperparameters: {}\n";

#[test]
fn a_full_disk_fails_the_run_with_its_reason_and_it_resumes_exactly_with_space() {
    let false = skip_without_root() else { return };
    let m = Mount::new("disk_full_run", "600k");
    let d = m.0.join("run");
    std::fs::create_dir_all(&d).unwrap();
    write(&d.join("run.yaml"), SPEC);
    let out = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    let s = Status::read(&d.join("status.json")).unwrap();
    assert_eq!(s.state, RunState::Failed);
    assert!(
        s.reason
            .as_deref()
            .unwrap()
            .contains("No space left on device"),
        "{s:?}"
    );
    assert_eq!(tmp_files(&d), Vec::<String>::new(), "temporary files left");
    whole_rows(&d.join("train.csv"));
    whole_rows(&d.join("eval.csv"));
    panda_rl::store::episodes::read_episodes(&d.join("episodes.bin")).unwrap();
    let ck = panda_rl::store::checkpoint::Checkpoint::read(&d.join("checkpoint.bin")).unwrap();
    let done: serde_json::Value = ck.get_json("run").unwrap();
    let done = done["episode"].as_u64().unwrap();
    assert!(done >= 5, "the disk filled before the first checkpoint");

    // With space again it resumes from its last checkpoint, exactly.
    m.resize("64m");
    let until = (done + 12).to_string();
    let out = runner()
        .args(["train", "--quiet", "--until", &until])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let full = scratch("disk_full_reference");
    write(&full.join("run.yaml"), SPEC);
    let out = runner()
        .args(["train", "--quiet", "--until", &until])
        .arg(&full)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    assert_same_run_output(&full, &d, "resumed run");
}

#[test]
fn a_sweep_on_a_full_disk_reports_the_failed_run_and_still_reports_the_others() {
    let false = skip_without_root() else { return };
    let m = Mount::new("disk_full_sweep", "1m");
    let text = "name: full\nout: out\ntasks: [point_reach, reach_target]\n\
        variants: {r: {algorithm: random}}\nseeds: [0]\nepisodes: 3000\nmax_steps: 25\n\
        task_settings: {point_reach: {episodes: 20}}\neval: {every: 5, episodes: 2}\n\
        checkpoint_every: 5\nsave_episodes: {train_every: 1}\nreport: {window: 2}\n";
    write(&m.0.join("sweep.yaml"), text);
    let out = runner()
        .current_dir(&m.0)
        .args(["sweep", "--quiet", "--jobs", "1", "sweep.yaml"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(stdout.contains("No space left on device"), "{stdout}");
    let o = m.0.join("out");
    let small = o.join("point_reach/r/seed0");
    let big = o.join("reach_target/r/seed0");
    assert_eq!(
        Status::read(&small.join("status.json")).unwrap().state,
        RunState::Done
    );
    assert_eq!(
        Status::read(&big.join("status.json")).unwrap().state,
        RunState::Failed
    );
    assert_eq!(tmp_files(&big), Vec::<String>::new());

    let st = common::succeeds(runner().args(["sweep", "status"]).arg(&o));
    let table = String::from_utf8_lossy(&st.stdout);
    let note = table
        .lines()
        .find(|l| l.starts_with("#1 failed: "))
        .unwrap_or_else(|| panic!("{table}"));
    assert!(note.contains("No space left on device"), "{note}");

    // A crash while writing leaves a torn last row: the report stops before it and says so.
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(big.join("eval.csv"))
        .unwrap();
    std::io::Write::write_all(&mut f, b"999,12").unwrap();
    drop(f);
    m.resize("64m");
    let rep = runner().arg("report").arg(&o).output().unwrap();
    let err = String::from_utf8_lossy(&rep.stderr);
    assert!(rep.status.success(), "{err}");
    assert!(
        err.contains("eval.csv: the last row is torn (6 bytes"),
        "{err}"
    );
    let md = std::fs::read_to_string(o.join("report/summary.md")).unwrap();
    assert!(
        md.contains("## Notes") && md.contains("the last row is torn"),
        "{md}"
    );
    let (_, scores) = panda_rl::store::csv::read_csv(&o.join("report/scores.csv")).unwrap();
    assert_eq!(scores.len(), 2, "both runs are in the report");
    let (_, evals) = panda_rl::store::csv::read_csv(&small.join("eval.csv")).unwrap();
    assert_eq!(evals.len(), 4);
}
