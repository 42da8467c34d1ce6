//! The Slurm backend against a real one-node Slurm (started by `scripts/slurm-local.sh up`):
//! arrays give the local backend's results, interrupted tasks resume exactly, bad submissions
//! leave the sweep folder consistent.

use crate::common;

use common::*;
use panda_rl::experiment::slurm::{self, SchedulerView, Submission};
use panda_rl::store::run_folder::{RunState, Session, Status};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Starts the local cluster once per test binary (idempotent) and returns its SLURM_CONF.
fn cluster() -> &'static Path {
    static CONF: OnceLock<PathBuf> = OnceLock::new();
    CONF.get_or_init(|| {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-local.sh");
        let out = Command::new(&script).arg("up").output().unwrap();
        assert!(
            out.status.success(),
            "{} up failed (these tests need a one-node Slurm: scripts/setup.sh --slurm, as root):\n{}{}",
            script.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let dir = std::env::var("PANDA_RL_SLURM_DIR").unwrap_or_else(|_| "/tmp/panda-rl-slurm".into());
        PathBuf::from(dir).join("slurm.conf")
    })
}

fn slurm_cmd(program: &str) -> Command {
    let mut c = Command::new(program);
    c.env("SLURM_CONF", cluster());
    c
}

/// Runs a Slurm command and asserts success.
fn slurm_ok(program: &str, args: &[&str]) -> String {
    let o = slurm_cmd(program).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{program} {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn scheduler(jobs: &[String]) -> SchedulerView {
    let o = slurm_cmd("squeue")
        .args(["-h", "-r", "-t", "all", "-o", "%F|%K|%T|%r", "-j"])
        .arg(jobs.join(","))
        .output()
        .unwrap();
    slurm::parse_squeue(&String::from_utf8_lossy(&o.stdout))
}

fn runner_in(dir: &Path) -> Command {
    let mut c = runner();
    c.current_dir(dir).env("SLURM_CONF", cluster());
    c
}

fn sweep_yaml(name: &str, variants: &[&str], seeds: &str, episodes: u64, every: u64) -> String {
    let mut v = String::new();
    for n in variants {
        v.push_str(&format!("  {n}: {{algorithm: random}}\n"));
    }
    format!(
        "name: {name}\nout: unused\ntasks: [point_reach]\nvariants:\n{v}seeds: {seeds}\n\
         episodes: {episodes}\nmax_steps: 40\neval: {{every: 5, episodes: 3}}\n\
         checkpoint_every: {every}\nsave_episodes: {{train_every: 7}}\n"
    )
}

fn run_dirs(out: &Path, variants: &[&str], seeds: &[u64]) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for n in variants {
        for s in seeds {
            v.push(out.join("point_reach").join(n).join(format!("seed{s}")));
        }
    }
    v
}

fn local_sweep(dir: &Path, out: &str) {
    let o = runner_in(dir)
        .args([
            "sweep",
            "sweep.yaml",
            "--quiet",
            "--jobs",
            "2",
            "--out",
            out,
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "local sweep failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Submits with the Slurm backend; returns stdout.
fn submit(dir: &Path, out: &str, extra: &[&str]) -> String {
    let o = runner_in(dir)
        .args(["sweep", "sweep.yaml", "--backend", "slurm", "--out", out])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "submission failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn submissions(out: &Path) -> Vec<Submission> {
    slurm::read_submissions(out).unwrap()
}

fn status(dir: &Path) -> Option<Status> {
    Status::read(&dir.join("status.json"))
}

fn finished(dir: &Path, episodes: u64) -> bool {
    status(dir).is_some_and(|s| s.state == RunState::Done && s.episode == episodes)
}

/// Everything a failing test should show: task states, task logs, run states.
fn diagnose(out: &Path, runs: &[PathBuf]) -> String {
    let jobs: Vec<String> = submissions(out).into_iter().map(|s| s.job_id).collect();
    let mut s = format!("submissions: {jobs:?}\nscheduler: {:?}\n", scheduler(&jobs));
    if let Ok(rd) = std::fs::read_dir(out.join("slurm/logs")) {
        for e in rd.flatten() {
            s.push_str(&format!(
                "--- {}\n{}",
                e.path().display(),
                std::fs::read_to_string(e.path()).unwrap_or_default()
            ));
        }
    }
    for r in runs {
        s.push_str(&format!("{}: {:?}\n", r.display(), status(r)));
    }
    s
}

/// Polls `done` every 50 ms, calling `step` in between; panics with diagnostics on timeout.
fn poll(what: &str, limit: Duration, diag: impl Fn() -> String, mut step: impl FnMut() -> bool) {
    let start = Instant::now();
    while !step() {
        assert!(
            start.elapsed() < limit,
            "timed out after {limit:?} waiting for {what}\n{}",
            diag()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn same_results(a: &Path, b: &Path) {
    for f in ["train.csv", "eval.csv"] {
        assert_eq!(
            csv_without_wall_clock(&a.join(f)),
            csv_without_wall_clock(&b.join(f)),
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
    assert_eq!(
        std::fs::read(a.join("episodes.bin")).unwrap(),
        std::fs::read(b.join("episodes.bin")).unwrap(),
        "episodes.bin differs between {} and {}",
        a.display(),
        b.display()
    );
}

fn no_active_task(out: &Path) -> bool {
    let subs = submissions(out);
    let jobs: Vec<String> = subs.iter().map(|s| s.job_id.clone()).collect();
    let view = scheduler(&jobs);
    subs.iter().all(|s| {
        s.indices
            .iter()
            .all(|&i| !view.get(&s.task_key(i)).is_some_and(|t| t.is_active()))
    })
}

#[test]
fn array_results_equal_the_local_backend() {
    let false = skip_without_slurm() else { return };
    let d = scratch("slurm_array");
    let variants = ["a", "b"];
    write(
        &d.join("sweep.yaml"),
        &sweep_yaml("tiny", &variants, "[3, 8]", 40, 5),
    );
    local_sweep(&d, "local");
    let stdout = submit(&d, "array", &["--array-limit", "2", "--time", "10"]);
    assert!(stdout.contains("4 in this array (--array=0-3)"), "{stdout}");
    let out = d.join("array");
    let subs = submissions(&out);
    assert_eq!(subs.len(), 1);
    let job = subs[0].job_id.clone();
    assert_eq!(subs[0].indices, vec![0, 1, 2, 3]);
    assert!(
        stdout.contains(&format!("submitted array job {job}")),
        "{stdout}"
    );

    let runs = run_dirs(&out, &variants, &[3, 8]);
    poll(
        "the array to finish",
        Duration::from_secs(240),
        || diagnose(&out, &runs),
        || runs.iter().all(|r| finished(r, 40)) && no_active_task(&out),
    );
    for (r, l) in runs
        .iter()
        .zip(run_dirs(&d.join("local"), &variants, &[3, 8]))
    {
        same_results(r, &l);
    }
    let view = scheduler(std::slice::from_ref(&job));
    for i in 0..4 {
        // Tasks end COMPLETED (or have vanished from the controller, which counts as ended).
        if let Some(t) = view.get(&(job.clone(), i)) {
            assert_eq!(t.state, "COMPLETED", "task {i}");
        }
        let log = out.join(format!("slurm/logs/tiny_{job}_{i}.out"));
        let text =
            std::fs::read_to_string(&log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        assert!(
            text.contains(&format!("array index {i} -> point_reach"))
                && text.contains("exit code 0"),
            "{text}"
        );
    }

    let o = runner_in(&d)
        .args(["sweep", "status", "array"])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(table.contains("4 runs: 4 done"), "{table}");
    for i in 0..4 {
        let row = table
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{i} ")))
            .unwrap();
        assert!(
            row.contains(&format!("{job}_{i}")) && row.contains("done"),
            "{row}"
        );
        assert!(row.contains("COMPLETED") || row.contains("gone"), "{row}");
    }

    // Everything is finished: a resubmission submits nothing.
    let stdout = submit(&d, "array", &[]);
    assert!(stdout.contains("nothing to submit"), "{stdout}");
    assert_eq!(submissions(&out).len(), 1);
}

#[test]
fn requeued_warned_and_cancelled_tasks_resume_identically() {
    let false = skip_without_slurm() else { return };
    let d = scratch("slurm_interrupt");
    let variants = ["r"];
    let episodes = 1500;
    write(
        &d.join("sweep.yaml"),
        &sweep_yaml("intr", &variants, "3", episodes, 20),
    );
    local_sweep(&d, "local");
    submit(&d, "cluster", &[]);
    let out = d.join("cluster");
    let job = submissions(&out)[0].job_id.clone();
    let runs = run_dirs(&out, &variants, &[0, 1, 2]);

    // Task 0 is requeued by the scheduler (SIGTERM), task 1 gets the warning signal that
    // precedes a time limit (it checkpoints and requeues itself), task 2 is cancelled and
    // then resubmitted. Each is interrupted while running, after a checkpoint.
    let mut interrupted = [false; 3];
    let mut resubmitted = false;
    let mut waiting: [Option<Instant>; 3] = [None; 3];
    poll(
        "the interrupted runs to finish",
        Duration::from_secs(300),
        || diagnose(&out, &runs),
        || {
            let subs = submissions(&out);
            let jobs: Vec<String> = subs.iter().map(|s| s.job_id.clone()).collect();
            let view = scheduler(&jobs);
            for (i, r) in runs.iter().enumerate() {
                let task = view.get(&(job.clone(), i));
                if !interrupted[i] {
                    let s = status(r);
                    assert!(
                        !finished(r, episodes),
                        "run {i} finished before it could be interrupted"
                    );
                    let mid_run = s
                        .is_some_and(|s| s.state == RunState::Running && s.episode >= 60)
                        && r.join("checkpoint.bin").exists()
                        && task.is_some_and(|t| t.state == "RUNNING");
                    if mid_run {
                        let id = format!("{job}_{i}");
                        match i {
                            0 => slurm_ok("scontrol", &["requeue", &id]),
                            1 => slurm_ok("scancel", &["--signal=USR1", "--batch", &id]),
                            _ => slurm_ok("scancel", &[&id]),
                        };
                        interrupted[i] = true;
                    }
                }
                // A requeued task waits two minutes before it may start again; skip that, but
                // only once its old launch credential (revoked, with one-second resolution) is
                // older than a second, or the new launch is refused as "credential revoked".
                if task.is_some_and(|t| t.state == "PENDING" && t.reason == "BeginTime") {
                    let since = *waiting[i].get_or_insert_with(Instant::now);
                    if since.elapsed() >= Duration::from_secs(2) {
                        let id = format!("JobId={job}_{i}");
                        slurm_ok("scontrol", &["update", &id, "StartTime=now"]);
                        waiting[i] = None;
                    }
                } else {
                    waiting[i] = None;
                }
            }
            let cancelled_and_stopped = interrupted[2]
                && status(&runs[2]).is_some_and(|s| s.state == RunState::Stopped)
                && !view.get(&(job.clone(), 2)).is_some_and(|t| t.is_active());
            if !resubmitted && cancelled_and_stopped {
                let stdout = submit(&d, "cluster", &[]);
                resubmitted = true;
                let subs = submissions(&out);
                assert_eq!(subs.len(), 2, "{stdout}");
                // Only the cancelled run goes into the new array; the others are still
                // queued or running (or finished).
                assert_eq!(subs[1].indices, vec![2], "{stdout}");
                assert!(stdout.contains("(--array=2)"), "{stdout}");
            }
            resubmitted && runs.iter().all(|r| finished(r, episodes)) && no_active_task(&out)
        },
    );
    for (r, l) in runs
        .iter()
        .zip(run_dirs(&d.join("local"), &variants, &[0, 1, 2]))
    {
        same_results(r, &l);
        // Each run started twice, the second time from a checkpoint after episode 0.
        let sessions: Vec<Session> =
            serde_json::from_slice(&std::fs::read(r.join("versions.json")).unwrap()).unwrap();
        assert_eq!(sessions.len(), 2, "{}", r.display());
        assert!(sessions[1].from_episode >= 60, "{}", r.display());
    }
    let log = |job: &str, i: usize| {
        std::fs::read_to_string(out.join(format!("slurm/logs/intr_{job}_{i}.out"))).unwrap()
    };
    assert!(log(&job, 0).contains("restart 1"), "{}", log(&job, 0));
    let warned = log(&job, 1);
    assert!(
        warned.contains("exit code 3")
            && warned.contains("requeueing")
            && warned.contains("restart 1"),
        "{warned}"
    );
    let second = submissions(&out)[1].job_id.clone();
    assert!(
        log(&second, 2).contains("resuming after episode"),
        "{}",
        log(&second, 2)
    );
}

#[test]
fn rejected_submission_records_no_job_and_leaves_folders_consistent() {
    let false = skip_without_slurm() else { return };
    let d = scratch("slurm_rejected");
    write(
        &d.join("sweep.yaml"),
        &sweep_yaml("rej", &["a"], "2", 10, 5),
    );
    let o = runner_in(&d)
        .args(["sweep", "sweep.yaml", "--backend", "slurm", "--out", "rej"])
        .args(["--partition", "no_such_partition"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("sbatch rejected")
            && err.contains("invalid partition")
            && err.contains("nothing was submitted"),
        "{err}"
    );
    let out = d.join("rej");
    assert!(!out.join("slurm/submissions.jsonl").exists());
    for r in run_dirs(&out, &["a"], &[0, 1]) {
        assert!(r.join("run.yaml").exists() && !r.join("status.json").exists());
    }
    let o = runner_in(&d)
        .args(["sweep", "status", "rej"])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("2 runs: 2 new") && !table.contains("scheduler"),
        "{table}"
    );
    // The same command with a valid partition would submit both runs.
    let stdout = submit(&d, "rej", &["--partition", "debug", "--emit-only"]);
    assert!(stdout.contains("2 in this array (--array=0-1)"), "{stdout}");
}

/// A trainer SIGKILLed with no signal before it, inside its first checkpoint interval (an OOM
/// kill, a dead node): the resubmitted task starts the run over by itself and finishes it with
/// the local backend's bytes.
#[test]
fn a_task_killed_before_its_first_checkpoint_is_resubmitted_and_finishes() {
    let false = skip_without_slurm() else { return };
    let d = scratch("slurm_first_interval");
    let variants = ["k"];
    let episodes = 1500;
    write(
        &d.join("sweep.yaml"),
        &sweep_yaml("first", &variants, "[4]", episodes, 1000),
    );
    local_sweep(&d, "local");
    submit(&d, "cluster", &[]);
    let out = d.join("cluster");
    let runs = run_dirs(&out, &variants, &[4]);
    let run = &runs[0];
    poll(
        "the run to start",
        Duration::from_secs(120),
        || diagnose(&out, &runs),
        || status(run).is_some_and(|s| s.state == RunState::Running && s.episode >= 5),
    );
    let pid = status(run).unwrap().pid;
    let kill = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    assert!(
        !run.join("checkpoint.bin").exists() && run.join("checkpoint.none").exists(),
        "the kill must land before the first checkpoint"
    );
    poll(
        "the killed task to end",
        Duration::from_secs(60),
        || diagnose(&out, &runs),
        || no_active_task(&out),
    );
    assert!(!finished(run, episodes));
    let stdout = submit(&d, "cluster", &[]);
    assert!(stdout.contains("(--array=0)"), "{stdout}");
    wait_finished(&out, &runs, episodes);
    same_results(run, &run_dirs(&d.join("local"), &variants, &[4])[0]);
    let second = submissions(&out)[1].job_id.clone();
    let log = std::fs::read_to_string(out.join(format!("slurm/logs/first_{second}_0.out")));
    let log = log.unwrap();
    assert!(
        log.contains("stopped before its first checkpoint") && log.contains("exit code 0"),
        "{log}"
    );
}

/// The runner with the cluster's SLURM_CONF in `dir`, `PATH` starting with `first` if given.
fn runner_with_path(dir: &Path, first: Option<&Path>) -> Command {
    let mut c = runner_in(dir);
    if let Some(f) = first {
        let path = std::env::var("PATH").unwrap_or_default();
        c.env("PATH", format!("{}:{path}", f.display()));
    }
    c
}

fn out_text(o: &std::process::Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn wait_finished(out: &Path, runs: &[PathBuf], episodes: u64) {
    poll(
        "every run to finish",
        Duration::from_secs(300),
        || diagnose(out, runs),
        || runs.iter().all(|r| finished(r, episodes)) && no_active_task(out),
    );
}

#[test]
fn a_grid_beyond_max_array_size_runs_as_several_arrays() {
    let false = skip_without_slurm() else { return };
    let d = scratch("slurm_split");
    write(
        &d.join("sweep.yaml"),
        &sweep_yaml("split", &["a", "b"], "2", 10, 5),
    );
    let o = runner_in(&d)
        .args([
            "sweep",
            "sweep.yaml",
            "--backend",
            "slurm",
            "--out",
            "split",
        ])
        .env("PANDA_RL_MAX_ARRAY_SIZE", "3")
        .output()
        .unwrap();
    let (stdout, stderr) = out_text(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stdout.contains("4 in this array (grid indices 0-3, split into 2 arrays"),
        "{stdout}"
    );
    let out = d.join("split");
    let subs = submissions(&out);
    assert_eq!(subs.len(), 2, "{stdout}");
    assert_eq!(
        (subs[0].offset, subs[0].indices.clone()),
        (0, vec![0, 1, 2])
    );
    assert_eq!((subs[1].offset, subs[1].indices.clone()), (3, vec![3]));
    let script = std::fs::read_to_string(out.join("slurm/array_3.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0\n"), "{script}");
    let runs = run_dirs(&out, &["a", "b"], &[0, 1]);
    wait_finished(&out, &runs, 10);
    // Array task 0 of the second array trained grid index 3 (variant b, seed 1).
    let log =
        std::fs::read_to_string(out.join(format!("slurm/logs/split_{}_0.out", subs[1].job_id)))
            .unwrap();
    assert!(
        log.contains("array index 3 -> point_reach b seed 1"),
        "{log}"
    );
    let o = runner_in(&d)
        .args(["sweep", "status", "split"])
        .output()
        .unwrap();
    let (table, _) = out_text(&o);
    let row3 = table
        .lines()
        .find(|l| l.trim_start().starts_with("3 "))
        .unwrap();
    assert!(row3.contains(&format!("{}_0", subs[1].job_id)), "{table}");
}

/// A stand-in for sbatch that really submits, then fails the way a busy controller or a full
/// disk would: `timeout` reports an error after queueing, `ledger` makes the submissions file
/// unwritable.
fn fake_sbatch(dir: &Path, mode: &str, ledger: &Path) -> PathBuf {
    let bin = dir.join(format!("fake_{mode}"));
    std::fs::create_dir_all(&bin).unwrap();
    let action = match mode {
        "timeout" => "echo 'sbatch: error: Batch job submission failed: Socket timed out on send/recv operation' >&2\nexit 1".to_string(),
        _ => format!("mkdir '{}'\necho \"$out\"", ledger.display()),
    };
    let real = String::from_utf8(
        Command::new("sh")
            .args(["-c", "command -v sbatch"])
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    let script = format!(
        "#!/bin/sh\nout=$('{}' \"$@\") || exit $?\n{action}\n",
        real.trim()
    );
    let p = bin.join("sbatch");
    write(&p, &script);
    std::fs::set_permissions(&p, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    bin
}

#[test]
fn a_submission_whose_sbatch_or_record_fails_after_queueing_is_never_duplicated() {
    let false = skip_without_slurm() else { return };
    let d = scratch("slurm_ledger");
    write(
        &d.join("sweep.yaml"),
        &sweep_yaml("led", &["a"], "2", 10, 5),
    );

    // sbatch queues the array, then reports a timeout: the job is found by its comment.
    let out = d.join("t");
    let bin = fake_sbatch(&d, "timeout", &out.join("slurm/submissions.jsonl"));
    let o = runner_with_path(&d, Some(&bin))
        .args(["sweep", "sweep.yaml", "--backend", "slurm", "--out", "t"])
        .output()
        .unwrap();
    let (stdout, stderr) = out_text(&o);
    assert!(o.status.success(), "{stdout}{stderr}");
    let subs = submissions(&out);
    assert_eq!(subs.len(), 1, "{stdout}");
    assert!(
        stdout.contains(&format!(
            "sbatch failed (exit status: 1: sbatch: error: Batch job submission failed: Socket timed out on send/recv operation) but queued array job {} (comment panda-rl:{}) anyway",
            subs[0].job_id, subs[0].token
        )),
        "{stdout}"
    );
    let again = submit(&d, "t", &[]);
    assert!(
        again.contains("nothing to submit") && submissions(&out).len() == 1,
        "{again}"
    );
    wait_finished(&out, &run_dirs(&out, &["a"], &[0, 1]), 10);

    // sbatch succeeds but the ledger cannot be written: the job id and scancel are printed,
    // and the next submission records the job instead of submitting its runs again.
    let out = d.join("l");
    let ledger = out.join("slurm/submissions.jsonl");
    let bin = fake_sbatch(&d, "ledger", &ledger);
    let o = runner_with_path(&d, Some(&bin))
        .args(["sweep", "sweep.yaml", "--backend", "slurm", "--out", "l"])
        .output()
        .unwrap();
    let (stdout, stderr) = out_text(&o);
    assert_eq!(o.status.code(), Some(1), "{stdout}{stderr}");
    let job = stdout
        .strip_prefix("submitted array job ")
        .and_then(|r| r.split_whitespace().next())
        .unwrap_or_else(|| panic!("no job id printed: {stdout}"))
        .to_string();
    assert!(
        stderr.contains(&format!(
            "sbatch queued array job {job}, but recording it in"
        )) && stderr.contains(&format!("`scancel {job}` cancels it")),
        "{stderr}"
    );
    std::fs::remove_dir(&ledger).unwrap();
    let again = submit(&d, "l", &[]);
    assert!(
        again.contains(&format!("warning: array job {job} (comment panda-rl:"))
            && again.contains("recorded it now"),
        "{again}"
    );
    let subs = submissions(&out);
    assert_eq!(subs.len(), 1, "{again}");
    assert_eq!(subs[0].job_id, job);
    assert_eq!(subs[0].indices, vec![0, 1]);
    wait_finished(&out, &run_dirs(&out, &["a"], &[0, 1]), 10);
}

#[test]
fn held_tasks_are_shown_with_the_release_command_and_not_submitted_again() {
    let false = skip_without_slurm() else { return };
    let d = scratch("slurm_held");
    write(
        &d.join("sweep.yaml"),
        &sweep_yaml("held", &["a"], "2", 10, 5),
    );
    let stdout = submit(&d, "h", &["--sbatch-line=--hold"]);
    let out = d.join("h");
    let job = submissions(&out)[0].job_id.clone();
    let o = runner_in(&d)
        .args(["sweep", "status", "h"])
        .output()
        .unwrap();
    let (table, _) = out_text(&o);
    assert!(
        table.contains(&format!("#0 held: task {job}_0 is HELD (JobHeld"))
            && table.contains(&format!("`scontrol release {job}_0` lets it run")),
        "{stdout}\n{table}"
    );
    assert!(table.contains("scheduler: 2 held"), "{table}");
    assert!(!table.contains("without a queued"), "{table}");
    let again = submit(&d, "h", &[]);
    assert!(
        again.contains("nothing to submit")
            && again.contains(&format!("`scontrol release {job}_1` lets it run")),
        "{again}"
    );
    assert_eq!(submissions(&out).len(), 1);
    slurm_ok("scontrol", &["release", &job]);
    wait_finished(&out, &run_dirs(&out, &["a"], &[0, 1]), 10);
}
