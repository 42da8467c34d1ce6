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

/// `runner`, started as a sweep starts its runs: with single-threaded OpenBLAS already in the
/// environment, so it does not restart itself to pin it (each start loads LibTorch's 290
/// libraries; the restart doubles that). `tests/agent/rbf_learning.rs` starts it without.
pub fn runner() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_runner"));
    c.stdin(Stdio::null())
        .env(panda_rl::system::BLAS_THREADS_VAR, "1");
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

/// Every file of a folder and its subfolders (`tb/`) with its bytes (symlinks as their
/// target), sorted.
pub fn snapshot(d: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if std::fs::read_link(&p).is_err() && p.is_dir() {
            for (sub, bytes) in snapshot(&p) {
                v.push((format!("{name}/{sub}"), bytes));
            }
            continue;
        }
        let bytes = match std::fs::read_link(&p) {
            Ok(t) => t.to_string_lossy().as_bytes().to_vec(),
            Err(_) => std::fs::read(&p).unwrap(),
        };
        v.push((name, bytes));
    }
    v.sort();
    v
}

pub fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

/// The status a run folder's `status.json` holds, if it has a readable one.
pub fn run_status(run: &Path) -> Option<panda_rl::store::run_folder::Status> {
    panda_rl::store::run_folder::Status::read(&run.join("status.json"))
}

/// Writes `text` to `<dir>/sweep.yaml` with `OUT` replaced by `<dir>/out`; returns its path.
pub fn sweep_file(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("sweep.yaml");
    write(
        &p,
        &text.replace("OUT", &dir.join("out").display().to_string()),
    );
    p
}

/// `runner sweep --dry-run` of a file under the crate (e.g. `configs/cpu_study.yaml`) with
/// `--out` in a scratch folder; asserts success and that nothing was written; returns stdout.
pub fn dry_run(config: &str) -> String {
    let f = Path::new(env!("CARGO_MANIFEST_DIR")).join(config);
    let d = scratch(&format!("dry_{}", config.replace('/', "_")));
    let out = succeeds(
        runner()
            .args(["sweep", "--dry-run", "--out"])
            .arg(d.join("out"))
            .arg(&f),
    );
    assert!(!d.join("out").exists());
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `cmd`, asserts it succeeded (showing its stderr if not) and returns its output.
pub fn succeeds(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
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

/// Trains `text` uninterrupted in one folder; in another, SIGKILLs `runner train` once a
/// checkpoint exists and the run has moved past `min_episode`, resumes it, and asserts that the
/// logs and saved episodes equal the uninterrupted run's.
pub fn kill_and_resume_matches(name: &str, text: &str, min_episode: u64) {
    kill_inspect_and_resume_matches(name, text, min_episode, |_| {});
}

/// As [`kill_and_resume_matches`], handing the checkpoint the killed run left to `inspect`
/// before resuming it.
pub fn kill_inspect_and_resume_matches(
    name: &str,
    text: &str,
    min_episode: u64,
    inspect: impl Fn(&panda_rl::store::checkpoint::Checkpoint),
) {
    use panda_rl::store::run_folder::Status;
    let full = scratch(&format!("{name}_full"));
    write(&full.join("run.yaml"), text);
    train(&full);
    let killed = scratch(&format!("{name}_killed"));
    write(&killed.join("run.yaml"), text);
    let mut child = runner()
        .args(["train", "--quiet"])
        .arg(&killed)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    loop {
        if let Some(s) = Status::read(&killed.join("status.json")) {
            if s.episode > min_episode && killed.join("checkpoint.bin").exists() {
                break;
            }
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "run finished before it could be killed"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = std::fs::read_to_string(killed.join("train.csv")).unwrap();
    assert!(partial.lines().count() > 1);
    inspect(
        &panda_rl::store::checkpoint::Checkpoint::read(&killed.join("checkpoint.bin")).unwrap(),
    );
    train(&killed);
    assert_same_run_output(&full, &killed, &format!("{name} after SIGKILL and resume"));
}

/// Asserts that two run folders hold the same `train.csv` and `eval.csv` (but for the wall-clock
/// column) and the same `episodes.bin`; `what` names the comparison in the failure message.
pub fn assert_same_run_output(a: &Path, b: &Path, what: &str) {
    for f in ["train.csv", "eval.csv"] {
        assert_eq!(
            csv_without_wall_clock(&a.join(f)),
            csv_without_wall_clock(&b.join(f)),
            "{what}: {f} differs"
        );
    }
    assert_eq!(
        std::fs::read(a.join("episodes.bin")).unwrap(),
        std::fs::read(b.join("episodes.bin")).unwrap(),
        "{what}: saved episodes differ"
    );
    assert_eq!(
        event_scalars(a),
        event_scalars(b),
        "{what}: TensorBoard scalars differ"
    );
}

/// (step, tag, value) of every scalar in a run's TensorBoard event file (none without one),
/// leaving out steps/s (wall clock) and the learners' diagnostics (not checkpointed: an
/// episode resumed after a stop inside its updates reports its later updates only).
pub fn event_scalars(run: &Path) -> Vec<(i64, String, Option<f32>)> {
    use panda_rl::store::tensorboard::{read_events, What, EVENTS_FILE};
    let p = run.join("tb").join(EVENTS_FILE);
    if !p.exists() {
        return Vec::new();
    }
    let mut out = Vec::new();
    for e in read_events(&p).unwrap() {
        if let Some(What::Summary(s)) = e.what {
            for v in s.value {
                if !v.tag.contains("/perf/") && !v.tag.contains("/learner/") {
                    out.push((e.step, v.tag, v.simple_value));
                }
            }
        }
    }
    out
}

pub mod task_env;

/// A replay batch of `size` rows for (obs, goal, action) dims: observations, next
/// observations, goals and actions uniform in [-1, 1), drawn in that order, then one more draw
/// per row mapped to its reward; nothing done, every weight 1.
pub fn uniform_batch(
    rng: &mut panda_rl::rng::Rng,
    size: usize,
    (obs_dim, goal_dim, action_dim): (usize, usize, usize),
    reward: impl Fn(f32) -> f32,
) -> panda_rl::buffer::Batch {
    use rand::Rng as _;
    let mut u = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect() };
    let obs = u(size * obs_dim);
    let next_obs = u(size * obs_dim);
    let desired_goal = u(size * goal_dim);
    let action = u(size * action_dim);
    let reward = u(size).into_iter().map(reward).collect();
    panda_rl::buffer::Batch {
        size,
        obs_dim,
        goal_dim,
        action_dim,
        obs,
        action,
        reward,
        next_obs,
        desired_goal,
        done: vec![0.0; size],
        weights: vec![1.0; size],
        indices: (0..size).collect(),
        relabelled: vec![false; size],
    }
}

/// Whether the caller asked to skip the tests this machine cannot run (`PANDA_RL_TEST_FAST=1`,
/// as `scripts/test.sh --fast` sets). Without it nothing is skipped: such tests fail instead.
/// A test opens with `let false = skip_without_slurm() else { return };` (one line).
fn fast() -> bool {
    std::env::var_os("PANDA_RL_TEST_FAST").is_some_and(|v| v == "1")
}

/// Prints `skipped: <why>` past the harness's capture; returns true.
fn skipped(why: &str) -> bool {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "skipped: {why}");
    true
}

/// True, with a skip line, under [`fast`] when no local Slurm runs.
pub fn skip_without_slurm() -> bool {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-local.sh");
    fast()
        && !Command::new(script)
            .arg("status")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
        && skipped("no Slurm running (scripts/slurm-local.sh up starts one)")
}

/// True, with a skip line, under [`fast`] when this process is not root.
pub fn skip_without_root() -> bool {
    use std::os::unix::fs::MetadataExt;
    fast()
        && std::fs::metadata("/proc/self").map_or(true, |m| m.uid() != 0)
        && skipped("not root (mounting a tmpfs needs root)")
}

/// True, with a skip line, under [`fast`] when SB3's Python environment is missing.
pub fn skip_without_sb3() -> bool {
    fast()
        && !panda_rl::experiment::sb3::python().exists()
        && skipped("no SB3 environment (scripts/setup.sh --sb3 makes .venv-sb3)")
}
