//! Helpers shared by integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A fresh, empty folder under the target directory, unique per test name.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn runner() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_runner"));
    c.stdin(Stdio::null());
    c
}

/// A CSV without its last column (wall-clock seconds, the only non-deterministic field).
pub fn csv_without_wall_clock(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let (head, last) = line.rsplit_once(',').unwrap();
        assert!(
            last == "wall_seconds" || last.parse::<f64>().is_ok(),
            "last column of {} is not wall_seconds: {line}",
            path.display()
        );
        out.push_str(head);
        out.push('\n');
    }
    out
}

pub fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

/// Runs `runner train` to completion and asserts success.
pub fn train(dir: &Path) {
    let out = runner()
        .args(["train", "--quiet"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "runner train failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}
