//! The main job: sweeps, their resume and bad sweep files (a sweep's report and replays are in
//! sweep_report.rs).

use crate::common;

use common::*;

const GOOD: &str = "name: tiny\nout: OUT\ntasks: [point_reach]\nvariants:\n  random: {algorithm: random}\nseeds: 2\nepisodes: 10\nmax_steps: 30\neval: {every: 5, episodes: 2}\n";

#[test]
fn bad_sweep_files_give_clear_errors_and_write_nothing() {
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "yaml syntax",
            "name: x\ntasks: [point_reach\n",
            &["sweep.yaml"],
        ),
        (
            "unknown key",
            &format!("{GOOD}colour: blue\n"),
            &["unknown field `colour`"],
        ),
        (
            "unknown task",
            &GOOD.replace("[point_reach]", "[point_reach, fly]"),
            &["tasks[1]", "unknown task 'fly'", "valid tasks: "],
        ),
        (
            "unknown algorithm",
            &GOOD.replace("{algorithm: random}", "{algorithm: dqn9}"),
            &[
                "variants.random.algorithm",
                "unknown algorithm 'dqn9'",
                "valid algorithms: ",
                "random",
            ],
        ),
        (
            "wrong type",
            &GOOD.replace("episodes: 10", "episodes: many"),
            &["episodes", "invalid type"],
        ),
        (
            "zero episodes",
            &GOOD.replace("episodes: 10", "episodes: 0"),
            &["episodes: must be at least 1"],
        ),
        (
            "eval every 0",
            &GOOD.replace("every: 5", "every: 0"),
            &["eval.every: must be at least 1"],
        ),
        (
            "no seeds",
            &GOOD.replace("seeds: 2", "seeds: []"),
            &["seeds: give at least one seed"],
        ),
        (
            "duplicate seed",
            &GOOD.replace("seeds: 2", "seeds: [1, 1]"),
            &["seeds: seed 1 is listed twice"],
        ),
        (
            "variant name",
            &GOOD.replace("  random: {", "  ran/dom: {"),
            &["variants.ran/dom", "names a folder"],
        ),
        (
            "unknown hyperparameter",
            &GOOD.replace(
                "{algorithm: random}",
                "{algorithm: random, hyperparameters: {lr: 1}}",
            ),
            &["variants.random.hyperparameters", "unknown field `lr`"],
        ),
        (
            "task settings",
            &format!("{GOOD}task_settings:\n  reach_target: {{eps: 0.1}}\n"),
            &["task_settings.reach_target", "not in `tasks`"],
        ),
        (
            "threshold",
            &format!("{GOOD}report: {{threshold: 1.5}}\n"),
            &["report.threshold: must be in (0, 1]"],
        ),
        (
            "threshold decimals",
            &format!("{GOOD}report: {{threshold: 0.8000001}}\n"),
            &["report.threshold: must have at most 6 decimals"],
        ),
        (
            "missing tasks",
            &GOOD.replace("tasks: [point_reach]\n", ""),
            &["missing field `tasks`"],
        ),
        (
            "negative eps",
            &format!("{GOOD}eps: -1\n"),
            &["eps: must be a positive number"],
        ),
        (
            "nested wrong type",
            &GOOD.replace(
                "{algorithm: random}",
                "{algorithm: sac, hyperparameters: {buffer: {per: {alpha: x}}}}",
            ),
            &["variants.random.hyperparameters.buffer.per.alpha: invalid type"],
        ),
        (
            "learner wrong type",
            &GOOD.replace(
                "{algorithm: random}",
                "{algorithm: rbf_dqn, hyperparameters: {value_hidden: [64, x]}}",
            ),
            &["variants.random.hyperparameters.value_hidden[1]: invalid type"],
        ),
        (
            "eval episodes 0",
            &GOOD.replace("episodes: 2}", "episodes: 0}"),
            &["eval.episodes: must be at least 1"],
        ),
        (
            "too many seeds",
            &GOOD.replace("seeds: 2", "seeds: 1000000"),
            &["seeds: 1000000 seeds is more than 10000"],
        ),
        (
            "buffer smaller than an episode",
            &GOOD.replace(
                "{algorithm: random}",
                "{algorithm: td3, hyperparameters: {buffer: {capacity: 30}}}",
            ),
            &["variants.random.hyperparameters.buffer.capacity", "31"],
        ),
        (
            "task eps out of range",
            &(GOOD.replace("[point_reach]", "[push_button]")
                + "task_settings:\n  push_button: {eps: 0.2}\n"),
            &["task_settings.push_button.eps", "below 0.1"],
        ),
        (
            "sweep eps out of range",
            &(GOOD.replace("[point_reach]", "[push_button]") + "eps: 0.5\n"),
            &["eps:", "push_button: eps must be below 0.1"],
        ),
        (
            "no variants",
            &GOOD
                .replace("  random: {algorithm: random}\n", "")
                .replace("variants:\n", "variants: {}\n"),
            &["variants: define at least one variant"],
        ),
    ];
    assert!(cases.len() >= 10);
    for (label, text, needles) in cases {
        let d = scratch(&format!("bad_sweep_{}", label.replace(' ', "_")));
        let f = sweep_file(&d, text);
        let out = runner()
            .args(["sweep", "--quiet"])
            .arg(&f)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{label}: accepted");
        assert!(
            err.contains("sweep.yaml"),
            "{label}: error does not name the file: {err}"
        );
        for n in *needles {
            assert!(err.contains(n), "{label}: error lacks `{n}`: {err}");
        }
        assert!(!d.join("out").exists(), "{label}: wrote output");
    }
    let out = runner()
        .args(["sweep", "/nonexistent/s.yaml"])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cannot read sweep file /nonexistent/s.yaml")
    );
}

#[test]
fn dry_run_lists_the_grid_and_writes_nothing() {
    let d = scratch("dry_run");
    let f = sweep_file(&d, GOOD);
    let out = runner()
        .args(["sweep", "--dry-run"])
        .arg(&f)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(
        text.contains("1 tasks x 1 variants x 2 seeds = 2 runs"),
        "{text}"
    );
    assert!(text.contains("point_reach/random/seed1"), "{text}");
    assert!(!d.join("out").exists());
}

#[test]
fn changed_sweep_is_refused_for_existing_runs() {
    let d = scratch("changed_sweep");
    let f = sweep_file(&d, GOOD);
    assert!(runner()
        .args(["sweep", "--quiet"])
        .arg(&f)
        .status()
        .unwrap()
        .success());
    let before = std::fs::read(d.join("out/point_reach/random/seed0/train.csv")).unwrap();
    write(
        &f,
        &std::fs::read_to_string(&f)
            .unwrap()
            .replace("max_steps: 30", "max_steps: 31"),
    );
    let out = runner()
        .args(["sweep", "--quiet"])
        .arg(&f)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("different spec") && err.contains("max_steps: 30 there, 31 in the sweep"),
        "{err}"
    );
    assert_eq!(
        before,
        std::fs::read(d.join("out/point_reach/random/seed0/train.csv")).unwrap()
    );
}

#[test]
fn a_missing_mjcf_directory_is_refused_before_any_run_naming_the_fix() {
    let d = scratch("sweep_no_mjcf_dir");
    let f = sweep_file(
        &d,
        "name: nomjcf\nout: OUT\ntasks: [reach_target]\nvariants:\n  random: {algorithm: random}\nseeds: [0]\nepisodes: 1\nmax_steps: 5\n",
    );
    let missing = d.join("no-such-checkout/mjcf");
    let out = runner()
        .args(["sweep", "--quiet"])
        .arg(&f)
        .env("PANDA_RL_MJCF_DIR", &missing)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "the MJCF directory {} does not exist (PANDA_RL_MJCF_DIR names it)",
            missing.display()
        )) && err.contains("set PANDA_RL_MJCF_DIR to the mjcf/ of a checkout"),
        "{err}"
    );
    assert!(!d.join("out").exists(), "a run folder was written");
    // `sweep status` and `report` only read the run folders: they need no MJCF files.
    common::succeeds(runner().args(["sweep", "--quiet"]).arg(&f));
    let summary = d.join("out/report/summary.md");
    let written = std::fs::read(&summary).unwrap();
    std::fs::remove_file(&summary).unwrap();
    for command in [&["sweep", "status"][..], &["report"][..]] {
        common::succeeds(
            runner()
                .args(command)
                .arg(d.join("out"))
                .env("PANDA_RL_MJCF_DIR", &missing),
        );
    }
    assert_eq!(std::fs::read(&summary).unwrap(), written);
}

#[test]
fn killed_sweep_resumes_to_the_same_results() {
    let text = "name: kill\nout: OUT\ntasks: [point_reach]\nvariants:\n  random: {algorithm: random}\nseeds: [0, 1]\nepisodes: 4000\nmax_steps: 25\neval: {every: 50, episodes: 2}\ncheckpoint_every: 20\nsave_episodes: {train_every: 500}\n";
    let full = scratch("kill_sweep_full");
    let f_full = sweep_file(&full, text);
    assert!(runner()
        .args(["sweep", "--quiet"])
        .arg(&f_full)
        .status()
        .unwrap()
        .success());

    let d = scratch("kill_sweep_killed");
    let f = sweep_file(&d, text);
    let mut parent = runner()
        .args(["sweep", "--quiet", "--jobs", "2"])
        .arg(&f)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let runs: Vec<_> = [0, 1]
        .iter()
        .map(|s| d.join(format!("out/point_reach/random/seed{s}")))
        .collect();
    let statuses = || -> Option<Vec<panda_rl::store::run_folder::Status>> {
        runs.iter().map(|r| run_status(r)).collect()
    };
    loop {
        if let Some(st) = statuses() {
            if st.iter().all(|s| s.episode > 100)
                && runs.iter().all(|r| r.join("checkpoint.bin").exists())
            {
                break;
            }
        }
        assert!(
            parent.try_wait().unwrap().is_none(),
            "sweep ended before it could be killed"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let child_pids: Vec<u32> = statuses().unwrap().iter().map(|s| s.pid).collect();
    parent.kill().unwrap();
    for pid in child_pids {
        let _ = std::process::Command::new("kill")
            .args(["-9", &pid.to_string()])
            .status();
    }
    parent.wait().unwrap();
    for r in &runs {
        let st = run_status(r).unwrap();
        assert!(st.episode < 4000, "a run finished before the kill");
    }
    common::succeeds(runner().args(["sweep", "--quiet"]).arg(&f));
    for s in [0, 1] {
        let a = full.join(format!("out/point_reach/random/seed{s}"));
        let b = d.join(format!("out/point_reach/random/seed{s}"));
        for f in ["train.csv", "eval.csv"] {
            assert_eq!(
                csv_without_wall_clock(&a.join(f)),
                csv_without_wall_clock(&b.join(f)),
                "seed{s} {f}"
            );
        }
        assert_eq!(
            std::fs::read(a.join("episodes.bin")).unwrap(),
            std::fs::read(b.join("episodes.bin")).unwrap()
        );
    }
}

#[test]
fn rendered_gif_has_one_frame_per_step_and_is_not_blank() {
    let d = scratch("render_gif");
    write(
        &d.join("run.yaml"),
        "task: point_reach\nalgorithm: random\nseed: 4\nepisodes: 5\nmax_steps: 20\neval: {every: 5, episodes: 1}\n",
    );
    train(&d);
    let gif_path = d.join("ep.gif");
    let out = runner()
        .arg("replay")
        .arg(&d)
        .args(["--episode", "0", "--render"])
        .arg(&gif_path)
        .arg("--frames")
        .arg(d.join("frames"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ep = &panda_rl::store::episodes::read_episodes(&d.join("episodes.bin")).unwrap()[0];
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts
        .read_info(std::fs::File::open(&gif_path).unwrap())
        .unwrap();
    let mut frames = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        frames.push(f.buffer.to_vec());
    }
    // The initial state plus one frame per step.
    assert_eq!(frames.len(), ep.steps() + 1);
    assert_eq!(
        std::fs::read_dir(d.join("frames")).unwrap().count(),
        ep.steps() + 1
    );
    for (i, f) in frames.iter().enumerate() {
        let distinct: std::collections::BTreeSet<&[u8]> = f.chunks(4).collect();
        assert!(
            distinct.len() > 10,
            "frame {i} is blank ({} colours)",
            distinct.len()
        );
    }
    assert_ne!(
        frames[0],
        frames[frames.len() - 1],
        "the point mass should move"
    );
}

#[test]
fn render_without_egl_display_is_a_clear_error() {
    let d = scratch("render_no_egl");
    write(
        &d.join("run.yaml"),
        "task: point_reach\nalgorithm: random\nseed: 4\nepisodes: 5\nmax_steps: 10\neval: {every: 5, episodes: 1}\n",
    );
    train(&d);
    // Point Mesa at a folder without drivers: no EGL display can be made.
    let out = runner()
        .arg("replay")
        .arg(&d)
        .args(["--episode", "0", "--render"])
        .arg(d.join("x.gif"))
        .env("EGL_PLATFORM", "surfaceless")
        .env("LIBGL_DRIVERS_PATH", "/nonexistent")
        .env("__EGL_VENDOR_LIBRARY_DIRS", "/nonexistent")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("offscreen rendering: no EGL display could be made"),
        "{err}"
    );
    assert!(!d.join("x.gif").exists());
}

#[test]
fn ctrl_c_stops_every_run_with_a_checkpoint_and_the_rerun_completes_identically() {
    let text = "name: ctrlc\nout: OUT\ntasks: [point_reach]\nvariants:\n  random: {algorithm: random}\nseeds: [0, 1]\nepisodes: 4000\nmax_steps: 25\neval: {every: 50, episodes: 2}\ncheckpoint_every: 1000\nsave_episodes: {train_every: 500}\n";
    let full = scratch("ctrlc_full");
    let f_full = sweep_file(&full, text);
    assert!(runner()
        .args(["sweep", "--quiet"])
        .arg(&f_full)
        .status()
        .unwrap()
        .success());

    let d = scratch("ctrlc_stopped");
    let f = sweep_file(&d, text);
    let mut parent = runner()
        .args(["sweep", "--quiet", "--jobs", "2"])
        .arg(&f)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let runs: Vec<_> = [0, 1]
        .iter()
        .map(|s| d.join(format!("out/point_reach/random/seed{s}")))
        .collect();
    while !runs
        .iter()
        .all(|r| run_status(r).is_some_and(|s| s.episode > 100))
    {
        assert!(
            parent.try_wait().unwrap().is_none(),
            "sweep ended too early"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // What a terminal's Ctrl-C sends to the sweep.
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(parent.id() as i32),
        nix::sys::signal::Signal::SIGINT,
    )
    .unwrap();
    let code = parent.wait().unwrap().code();
    assert_eq!(code, Some(3), "a stopped sweep exits 3");
    for r in &runs {
        let s = run_status(r).unwrap();
        assert_eq!(
            s.state,
            panda_rl::store::run_folder::RunState::Stopped,
            "{}",
            r.display()
        );
        assert!(s.episode < 4000);
        // The checkpoint was taken at the stop, not only every 1000 episodes.
        let ck = panda_rl::store::checkpoint::Checkpoint::read(&r.join("checkpoint.bin")).unwrap();
        assert!(ck.has("run"));
    }
    common::succeeds(runner().args(["sweep", "--quiet"]).arg(&f));
    for s in [0, 1] {
        let a = full.join(format!("out/point_reach/random/seed{s}"));
        let b = d.join(format!("out/point_reach/random/seed{s}"));
        for f in ["train.csv", "eval.csv"] {
            assert_eq!(
                csv_without_wall_clock(&a.join(f)),
                csv_without_wall_clock(&b.join(f))
            );
        }
    }
}

/// A run that cannot open (here: a corrupt checkpoint) fails with its reason in the sweep's
/// summary, keeps its files as they were, and does not stop the other runs.
#[test]
fn a_run_that_cannot_resume_is_reported_with_its_reason() {
    let d = scratch("sweep_corrupt_run");
    let text = "name: x\nout: OUT\ntasks: [point_reach]\nvariants:\n  r: {algorithm: random}\nseeds: 2\nepisodes: 10\nmax_steps: 20\n";
    // The spec the sweep writes for seed 0, trained halfway by hand in the sweep's folder.
    std::fs::create_dir_all(d.join("probe")).unwrap();
    let probe = sweep_file(&d.join("probe"), text);
    assert!(runner()
        .args(["sweep", "--quiet"])
        .arg(&probe)
        .status()
        .unwrap()
        .success());
    let f = sweep_file(&d, text);
    let run0 = d.join("out/point_reach/r/seed0");
    std::fs::create_dir_all(&run0).unwrap();
    std::fs::copy(
        d.join("probe/out/point_reach/r/seed0/run.yaml"),
        run0.join("run.yaml"),
    )
    .unwrap();
    let out = runner()
        .args(["train", "--quiet", "--until", "5"])
        .arg(&run0)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    std::fs::write(run0.join("checkpoint.bin"), b"garbage").unwrap();
    let csv = std::fs::read(run0.join("train.csv")).unwrap();
    let status = std::fs::read(run0.join("status.json")).unwrap();

    let out = runner()
        .args(["sweep", "--quiet"])
        .arg(&f)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    let failed = stdout
        .lines()
        .position(|l| l.contains("FAILED") && l.ends_with("seed0"))
        .unwrap_or_else(|| panic!("{stdout}"));
    let reason = stdout.lines().nth(failed + 1).unwrap();
    assert!(
        reason.contains("reason: checkpoint") && reason.contains("is corrupt or truncated"),
        "{stdout}"
    );
    assert_eq!(csv, std::fs::read(run0.join("train.csv")).unwrap());
    assert_eq!(status, std::fs::read(run0.join("status.json")).unwrap());
    assert_eq!(
        csv_without_wall_clock(&d.join("out/point_reach/r/seed1/train.csv")),
        csv_without_wall_clock(&d.join("probe/out/point_reach/r/seed1/train.csv"))
    );
}
