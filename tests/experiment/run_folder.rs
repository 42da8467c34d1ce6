//! Run-folder reliability: transient errors never delete a run, logs whose checkpoint was lost
//! are not silently wiped, a run that never checkpointed starts over by itself.

use crate::common;

use common::*;
use panda_rl::store::run_folder::{RunState, Session, Status};
use std::path::Path;

fn spec(episodes: u64) -> String {
    format!(
        "task: point_reach\nalgorithm: random\nseed: 5\nepisodes: {episodes}\nmax_steps: 30\n\
         eval: {{every: 5, episodes: 2}}\ncheckpoint_every: 5\nsave_episodes: {{train_every: 3}}\n\
         hyperparameters: {{}}\n"
    )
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
    // A run that has checkpointed no longer says it never did.
    assert!(!d.join("checkpoint.none").exists());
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
    common::succeeds(runner().args(["train", "--quiet", "--restart"]).arg(&d));
    assert_same_run_output(&full, &d, "resumed run");
}

/// `runner train` with `PANDA_RL_KILL_AT=kill_at`, which must SIGKILL it.
fn killed_at(d: &Path, kill_at: &str) {
    use std::os::unix::process::ExitStatusExt;
    let out = runner()
        .args(["train", "--quiet"])
        .arg(d)
        .env("PANDA_RL_KILL_AT", kill_at)
        .output()
        .unwrap();
    assert_eq!(out.status.signal(), Some(9), "{kill_at}: {:?}", out.status);
}

/// Killed before its first checkpoint, a run holds `checkpoint.none` beside its logs and starts
/// over by itself; killed right after the first checkpoint's rename it resumes from that
/// checkpoint (and drops the marker); both end with the uninterrupted run's bytes.
#[test]
fn a_run_killed_before_its_first_checkpoint_starts_over_by_itself() {
    let full = scratch("never_ckpt_full");
    write(&full.join("run.yaml"), &spec(20));
    train(&full);
    assert!(!full.join("checkpoint.none").exists());

    let d = scratch("never_ckpt_killed");
    write(&d.join("run.yaml"), &spec(20));
    killed_at(&d, "append:train.csv:3");
    assert!(d.join("checkpoint.none").exists() && !d.join("checkpoint.bin").exists());
    assert!(
        std::fs::read_to_string(d.join("train.csv"))
            .unwrap()
            .lines()
            .count()
            >= 3
    );
    let out = common::succeeds(runner().args(["train", "--quiet"]).arg(&d));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("stopped before its first checkpoint"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_same_run_output(&full, &d, "started over");
    assert!(!d.join("checkpoint.none").exists());

    let d = scratch("first_ckpt_renamed");
    write(&d.join("run.yaml"), &spec(20));
    killed_at(&d, "checkpoint_renamed:1");
    assert!(d.join("checkpoint.none").exists() && d.join("checkpoint.bin").exists());
    train(&d);
    assert!(!d.join("checkpoint.none").exists());
    assert_same_run_output(&full, &d, "resumed after the first checkpoint");
    let sessions: Vec<Session> =
        serde_json::from_slice(&std::fs::read(d.join("versions.json")).unwrap()).unwrap();
    let starts: Vec<u64> = sessions.iter().map(|s| s.from_episode).collect();
    assert_eq!(starts, vec![0, 5]);
}

/// The run's train command with `PANDA_RL_MJCF_DIR` set: (exit code, stderr).
fn train_with_mjcf(d: &Path, mjcf: &Path, args: &[&str]) -> (Option<i32>, String) {
    let out = runner()
        .args(["train", "--quiet"])
        .args(args)
        .arg(d)
        .env("PANDA_RL_MJCF_DIR", mjcf)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// reach_target.xml includes panda.xml: editing only the included file (a copy of the MJCF
/// folder, so mjcf/ stays as it is) makes a resume refuse to mix two models; putting the file
/// back lets the run finish.
#[test]
fn an_edited_included_mjcf_file_is_detected_and_refused_on_resume() {
    let mjcf = scratch("mjcf_include_copy");
    for e in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), mjcf.join(e.file_name())).unwrap();
    }
    let scene = std::fs::read_to_string(mjcf.join("reach_target.xml")).unwrap();
    assert!(scene.contains(r#"<include file="panda.xml"/>"#), "{scene}");
    let d = scratch("mjcf_include_run");
    write(
        &d.join("run.yaml"),
        "task: reach_target\nalgorithm: random\nseed: 3\nepisodes: 4\nmax_steps: 10\n\
         eval: {every: 2, episodes: 1}\ncheckpoint_every: 2\nhyperparameters: {}\n",
    );
    let (code, err) = train_with_mjcf(&d, &mjcf, &["--until", "2"]);
    assert_eq!(code, Some(3), "{err}");

    // The session names the scene and both files it includes.
    let sessions: Vec<Session> =
        serde_json::from_slice(&std::fs::read(d.join("versions.json")).unwrap()).unwrap();
    let files: Vec<&str> = sessions[0].mjcf.iter().map(|(f, _)| f.as_str()).collect();
    assert_eq!(files, ["panda.xml", "reach_target.xml", "scene.xml"]);
    let old_hash = sessions[0].mjcf[0].1.clone();

    let panda = mjcf.join("panda.xml");
    let original = std::fs::read_to_string(&panda).unwrap();
    write(&panda, &format!("{original}<!-- edited -->\n"));
    let before = snapshot(&d);
    let (code, err) = train_with_mjcf(&d, &mjcf, &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("the MJCF files of task reach_target changed")
            && err.contains(&format!("(panda.xml: {old_hash} -> "))
            && !err.contains("reach_target.xml:")
            && !err.contains("scene.xml:"),
        "{err}"
    );
    assert_eq!(
        before,
        snapshot(&d),
        "a refused resume changed the run folder"
    );

    write(&panda, &original);
    let (code, err) = train_with_mjcf(&d, &mjcf, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        Status::read(&d.join("status.json")).unwrap().state,
        RunState::Done
    );
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .unwrap()
        .trim()
        .to_string()
}

fn lock_json(host: &str, boot: &str, pid: u32, heartbeat: u64) -> String {
    format!(
        r#"{{"host":"{host}","boot_id":"{boot}","pid":{pid},"start_ticks":null,"slurm_job":null,"slurm_task":null,"slurm_restart":null,"token":"t-{pid}","heartbeat":{heartbeat},"stale_seconds":600.0}}"#
    )
}

fn now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs()
}

#[test]
fn a_lock_from_a_dead_or_silent_owner_is_broken_a_live_one_is_not() {
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").unwrap();
    let boot = boot.trim();
    let mut dead = std::process::Command::new("true").spawn().unwrap();
    let dead_pid = dead.id();
    dead.wait().unwrap();
    // Killed and not reaped, as a killed sweep's runs stay until init reaps them.
    let mut zombie = std::process::Command::new("sleep")
        .arg("1000")
        .spawn()
        .unwrap();
    let zombie_pid = zombie.id();
    zombie.kill().unwrap();
    let state = || {
        let stat = std::fs::read_to_string(format!("/proc/{zombie_pid}/stat")).unwrap();
        stat.rsplit_once(") ").unwrap().1[..1].to_string()
    };
    wait_for(10, "the killed sleep to become a zombie", || state() == "Z");
    let host = hostname();
    for (label, lock, broken_because) in [
        (
            "dead pid here",
            lock_json(&host, boot, dead_pid, now()),
            Some(format!("pid {dead_pid} no longer runs on {host}")),
        ),
        (
            "zombie pid here",
            lock_json(&host, boot, zombie_pid, now()),
            Some(format!("pid {zombie_pid} no longer runs on {host}")),
        ),
        (
            "stale heartbeat elsewhere",
            lock_json("other-node", "x", 1234, now() - 3600),
            Some("its heartbeat is ".to_string()),
        ),
        (
            "live elsewhere",
            lock_json("other-node", "x", 1234, now()),
            None,
        ),
    ] {
        let d = scratch(&format!("lock_{}", label.replace(' ', "_")));
        write(&d.join("run.yaml"), &spec(10));
        write(&d.join("train.lock"), &lock);
        let before = snapshot(&d);
        let (code, err) = train_err(&d);
        // run.yaml is rewritten resolved before the lock is taken; nothing else may change.
        let others = |v: Vec<(String, Vec<u8>)>| -> Vec<(String, Vec<u8>)> {
            v.into_iter().filter(|(n, _)| n != "run.yaml").collect()
        };
        match broken_because {
            Some(why) => {
                assert_eq!(code, Some(0), "{label}: {err}");
                assert!(
                    err.contains("broke the lock") && err.contains(&why),
                    "{label}: {err}"
                );
                assert!(!d.join("train.lock").exists(), "{label}: lock left behind");
            }
            None => {
                assert_eq!(code, Some(4), "{label}: {err}");
                assert!(
                    err.contains("is being trained by pid 1234 on other-node, heartbeat "),
                    "{label}: {err}"
                );
                assert_eq!(
                    others(before),
                    others(snapshot(&d)),
                    "{label}: the folder changed"
                );
            }
        }
    }
    assert_eq!(state(), "Z", "the zombie was reaped before the test ended");
    zombie.wait().unwrap();
}

fn signal(pid: u32, sig: &str) {
    let ok = std::process::Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} {pid}");
}

/// Polls `cond` every 5 ms for at most `secs` seconds.
fn wait_for(secs: u64, what: &str, mut cond: impl FnMut() -> bool) {
    let end = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    while !cond() {
        assert!(
            std::time::Instant::now() < end,
            "timed out waiting for {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

fn checkpointed_past(d: &Path, episode: u64) -> bool {
    Status::read(&d.join("status.json")).is_some_and(|s| s.episode > episode)
        && d.join("checkpoint.bin").exists()
}

fn same_as(full: &Path, d: &Path) {
    assert_same_run_output(full, d, "uninterrupted run against this one");
}

/// A holder frozen past the stale timeout (SIGSTOP) loses the lock to a second process, which
/// finishes the run; woken up, the first notices before writing anything and leaves (exit 4).
#[test]
fn a_lock_whose_heartbeat_stops_is_broken_and_the_old_holder_leaves() {
    let text = spec(3000);
    let full = scratch("heartbeat_full");
    write(&full.join("run.yaml"), &text);
    train(&full);
    let d = scratch("heartbeat_shared");
    write(&d.join("run.yaml"), &text);
    let mut first = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .env("PANDA_RL_LOCK_STALE_SECONDS", "2")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(120, "a checkpoint", || {
        assert!(first.try_wait().unwrap().is_none(), "finished too early");
        checkpointed_past(&d, 40)
    });
    signal(first.id(), "-STOP");
    let mut busy = 0;
    let second = loop {
        let out = runner()
            .args(["train", "--quiet"])
            .arg(&d)
            .env("PANDA_RL_LOCK_STALE_SECONDS", "2")
            .output()
            .unwrap();
        if out.status.code() != Some(4) {
            break out;
        }
        busy += 1;
        assert!(busy < 200, "the stale lock was never broken");
    };
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(second.status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "broke the lock of {} held by pid {}",
            d.display(),
            first.id()
        )) && err.contains("heartbeat is"),
        "{err}"
    );
    signal(first.id(), "-CONT");
    let out = first.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{err}");
    assert!(err.contains("lost the lock of"), "{err}");
    same_as(&full, &d);
}

/// SIGKILL a trainer, then start two at once on its folder: exactly one resumes and finishes
/// the run exactly, the other leaves (exit 4) naming the one that trains.
#[test]
fn kill_then_two_competing_resumers_one_trains_the_other_leaves() {
    let text = spec(3000);
    let full = scratch("compete_full");
    write(&full.join("run.yaml"), &text);
    train(&full);
    let d = scratch("compete_shared");
    write(&d.join("run.yaml"), &text);
    let mut first = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_for(120, "a checkpoint", || {
        assert!(first.try_wait().unwrap().is_none(), "finished too early");
        checkpointed_past(&d, 40)
    });
    first.kill().unwrap();
    first.wait().unwrap();
    let start = || {
        runner()
            .args(["train", "--quiet"])
            .arg(&d)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (b, c) = (start(), start());
    let pids = [b.id(), c.id()];
    let outs = [b.wait_with_output().unwrap(), c.wait_with_output().unwrap()];
    let codes: Vec<Option<i32>> = outs.iter().map(|o| o.status.code()).collect();
    let winner = codes
        .iter()
        .position(|c| *c == Some(0))
        .expect("one trains");
    let loser = 1 - winner;
    let err = String::from_utf8_lossy(&outs[loser].stderr);
    assert_eq!(codes[loser], Some(4), "{err}");
    assert!(
        err.contains(&format!("is being trained by pid {} on ", pids[winner])),
        "{err}"
    );
    same_as(&full, &d);
}

/// The `train.lock` an older runner left (a `flock` file holding "pid N on host") is broken
/// once it is older than the stale timeout, and respected while it is fresh.
#[test]
fn an_old_format_lock_is_judged_by_its_age() {
    for (label, age, breaks) in [("old", 3600, true), ("fresh", 0, false)] {
        let d = scratch(&format!("legacy_lock_{label}"));
        write(&d.join("run.yaml"), &spec(10));
        write(&d.join("train.lock"), "pid 99 on oldhost");
        let f = std::fs::File::options()
            .write(true)
            .open(d.join("train.lock"))
            .unwrap();
        f.set_modified(std::time::SystemTime::now() - std::time::Duration::from_secs(age))
            .unwrap();
        drop(f);
        let (code, err) = train_err(&d);
        if breaks {
            assert_eq!(code, Some(0), "{label}: {err}");
            assert!(err.contains("past the 600 s timeout"), "{label}: {err}");
        } else {
            assert_eq!(code, Some(4), "{label}: {err}");
            assert!(
                err.contains("is being trained by an unknown process (train.lock is not a lock"),
                "{label}: {err}"
            );
        }
    }
}

#[test]
fn a_resume_removes_what_killed_checkpoint_writes_left_and_a_busy_run_does_not() {
    let d = scratch("stale_temps");
    write(&d.join("run.yaml"), &spec(10));
    until(&d, 5);
    let leftovers = [
        "checkpoint.bin.other-node.4242.tmp",
        "checkpoint.none.vm.17.tmp",
        "checkpoint.sb3.tmp.part",
        "checkpoint.sb3.resume.tmp",
    ];
    for name in leftovers {
        write(&d.join(name), "partial bytes");
    }
    write(&d.join("notes.tmp"), "a researcher's file");
    // Held by a live process elsewhere: the run is busy, and nothing is removed.
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").unwrap();
    write(
        &d.join("train.lock"),
        &lock_json("other-node", boot.trim(), 1234, now()),
    );
    let (code, err) = train_err(&d);
    assert_eq!(code, Some(4), "{err}");
    assert!(leftovers.iter().all(|n| d.join(n).exists()));
    std::fs::remove_file(d.join("train.lock")).unwrap();
    // The next trainer takes the lock and removes them, and nothing else: it resumes from
    // the checkpoint of episode 5.
    until(&d, 6);
    for name in leftovers {
        assert!(!d.join(name).exists(), "{name} left behind");
    }
    assert!(d.join("notes.tmp").exists());
    let sessions: Vec<Session> =
        serde_json::from_slice(&std::fs::read(d.join("versions.json")).unwrap()).unwrap();
    assert_eq!(sessions.last().unwrap().from_episode, 5);
}

/// A run resumed under another OpenBLAS core than its last session's (a machine of another
/// kind) warns, naming the change, and versions.json records both sessions' cores. Haswell
/// and Zen run the same kernels: only the recorded name differs.
#[test]
fn a_resume_under_another_blas_core_warns_and_records_both() {
    let d = scratch("resume_other_blas_core");
    write(&d.join("run.yaml"), &spec(10));
    let train = |core: &str, args: &[&str]| {
        let out = runner()
            .args(["train", "--quiet"])
            .args(args)
            .arg(&d)
            .env("OPENBLAS_CORETYPE", core)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, err) = train("Haswell", &["--until", "5"]);
    assert_eq!(code, Some(3), "{err}");
    assert!(!err.contains("warning: resuming"), "{err}");
    let (code, err) = train("Zen", &[]);
    assert_eq!(code, Some(0), "{err}");
    let warning = err
        .lines()
        .find(|l| l.starts_with("warning: resuming "))
        .unwrap_or_else(|| panic!("no warning: {err}"));
    assert!(
        warning.contains("blas core Haswell' -> '") && warning.contains("blas core Zen'"),
        "{warning}"
    );
    assert!(
        !warning.contains("git '"),
        "only the core changed: {warning}"
    );
    let sessions: Vec<Session> =
        serde_json::from_slice(&std::fs::read(d.join("versions.json")).unwrap()).unwrap();
    let cores: Vec<(u64, bool)> = sessions
        .iter()
        .map(|s| (s.from_episode, s.versions.cpu.ends_with("blas core Zen")))
        .collect();
    assert_eq!(cores, [(0, false), (5, true)]);
    assert!(sessions[0].versions.cpu.ends_with("blas core Haswell"));
}
