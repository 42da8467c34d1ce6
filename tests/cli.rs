//! The commands through the built binary (and, where a process-wide setting is the point, the
//! library's command bodies in-process): `tasks`, `versions`, `--version`, `replay --list` and
//! `--camera`, `train --out`, `--threads` and SIGHUP, `report` on a partial sweep,
//! `scripts/publish-study.sh`.

mod common;

use common::*;
use panda_rl::store::episodes::read_episodes;
use std::path::Path;
use std::process::Output;

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        text(&o.stdout),
        text(&o.stderr)
    );
    text(&o.stdout)
}

/// The number in `line` right after `word ` (e.g. "goal 3" -> 3).
fn number_after(line: &str, word: &str) -> usize {
    let at = line
        .find(&format!("{word} "))
        .unwrap_or_else(|| panic!("no '{word}' in {line}"));
    line[at + word.len() + 1..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("no number after '{word}' in {line}"))
}

#[test]
fn tasks_lists_every_task_with_the_sizes_its_env_has() {
    panda_rl::mujoco::init().unwrap();
    let out = ok(&runner().arg("tasks").output().unwrap());
    // A task's entry starts at an unindented line; its details are indented.
    let entries: Vec<(&str, Vec<&str>)> = out
        .split("\n\n")
        .filter(|e| !e.trim().is_empty())
        .map(|e| {
            let mut lines = e.lines();
            let head = lines.next().unwrap();
            assert!(!head.starts_with(' '), "{e}");
            (head, lines.collect())
        })
        .collect();
    let names: Vec<&str> = entries
        .iter()
        .map(|(h, _)| h.split(' ').next().unwrap())
        .collect();
    assert_eq!(names, panda_rl::env::tasks::NAMES, "{out}");
    // The paper's five tasks are study tasks; the debug task says it is one.
    for t in [
        "reach_target",
        "push_button",
        "toilet_seat_down",
        "open_drawer",
        "pick_and_lift",
    ] {
        let (head, _) = entries.iter().find(|(h, _)| h.starts_with(t)).unwrap();
        assert_eq!(*head, t, "a study task is not marked debug");
    }
    assert_eq!(entries.last().unwrap().0, "point_reach (debug task)");
    for (head, details) in &entries {
        let name = head.split(' ').next().unwrap();
        let sizes = details
            .iter()
            .find(|l| l.trim_start().starts_with("observation "))
            .unwrap_or_else(|| panic!("{name}: no sizes line"));
        let (obs, goal, action) = (
            number_after(sizes, "observation"),
            number_after(sizes, "goal"),
            number_after(sizes, "action"),
        );
        // The layout in parentheses adds up to the observation size.
        let layout = &sizes[sizes.find('(').unwrap() + 1..sizes.find(')').unwrap()];
        let parts: usize = layout
            .split(", ")
            .map(|p| p.rsplit(' ').next().unwrap().parse::<usize>().unwrap())
            .sum();
        assert_eq!(parts, obs, "{name}: {sizes}");
        // The sizes are the env's: what a reset returns and what a step accepts.
        let mut env = panda_rl::env::Env::new(&panda_rl::env::EnvConfig::new(name)).unwrap();
        let o = env.reset(0).unwrap();
        assert_eq!(o.observation.len(), obs, "{name}");
        assert_eq!(o.achieved_goal.len(), goal, "{name}");
        assert_eq!(o.desired_goal.len(), goal, "{name}");
        assert!(env.step(&vec![0.0; action + 1]).is_err(), "{name}");
        env.step(&vec![0.0; action]).unwrap();
        assert!(
            details.iter().any(|l| l.trim_start().starts_with("eps = ")),
            "{name}: no success tolerance"
        );
    }
}

#[test]
fn versions_and_dash_dash_version_print_what_a_run_records() {
    let v = ok(&runner().arg("versions").output().unwrap());
    let dash = ok(&runner().arg("--version").output().unwrap());
    assert_eq!(v, dash);
    // clap's short flag, alone and grouped, prints the same long text.
    for flag in ["-V", "-Vh"] {
        assert_eq!(ok(&runner().arg(flag).output().unwrap()), v, "{flag}");
    }
    let lines: Vec<&str> = v.lines().collect();
    assert_eq!(lines.len(), 5, "{v}");
    assert!(
        lines[0].starts_with(&format!("runner {} (git ", env!("CARGO_PKG_VERSION"))),
        "{v}"
    );
    // MuJoCo 2.2 (Debian's libmujoco-dev 2.2.2) is the one this crate binds.
    assert!(lines[1].starts_with("MuJoCo 2.2"), "{v}");
    for (line, key) in lines[2..].iter().zip(["LibTorch ", "BLAS ", "CPU "]) {
        assert!(line.starts_with(key) && line.len() > key.len(), "{v}");
    }
    // A run records the same versions in versions.json.
    let d = scratch("cli_versions");
    write(
        &d.join("run.yaml"),
        "task: point_reach\nalgorithm: random\nseed: 1\nepisodes: 2\nmax_steps: 5\neval: {every: 2, episodes: 1}\n",
    );
    train(&d);
    let sessions: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("versions.json")).unwrap()).unwrap();
    let rec = &sessions[0]["versions"];
    let s = |k: &str| rec[k].as_str().unwrap().to_string();
    assert_eq!(
        lines[0],
        format!("runner {} (git {})", s("panda_rl"), s("git_commit"))
    );
    assert_eq!(lines[1], format!("MuJoCo {}", s("mujoco")));
    assert_eq!(lines[2], format!("LibTorch {}", s("libtorch")));
    assert_eq!(lines[3], format!("BLAS {}", s("blas")));
    assert_eq!(lines[4], format!("CPU {}", s("cpu")));
}

/// OpenBLAS's forced core (which changes the bytes on a CPU wider than that core) is part of
/// what a run records; unset, OpenBLAS picks and the record says so.
#[test]
fn a_forced_blas_core_is_recorded() {
    let cpu_line = |core: Option<&str>| {
        let mut cmd = runner();
        cmd.arg("versions").env_remove("OPENBLAS_CORETYPE");
        if let Some(c) = core {
            cmd.env("OPENBLAS_CORETYPE", c);
        }
        let out = ok(&cmd.output().unwrap());
        out.lines().nth(4).unwrap().to_string()
    };
    let auto = cpu_line(None);
    assert!(auto.ends_with("; blas core auto"), "{auto}");
    let forced = cpu_line(Some("Haswell"));
    assert!(
        forced.contains("; blas threads 1; blas core Haswell"),
        "{forced}"
    );
}

/// A short reach_target run that saves its episodes (rendering needs a Panda scene).
fn panda_run(name: &str) -> std::path::PathBuf {
    let d = scratch(name);
    write(
        &d.join("run.yaml"),
        "task: reach_target\nalgorithm: random\nseed: 2\nepisodes: 3\nmax_steps: 4\n\
         eval: {every: 3, episodes: 1}\nsave_episodes: {train_every: 2}\n",
    );
    train(&d);
    d
}

#[test]
fn replay_list_shows_every_saved_episode() {
    let d = panda_run("cli_replay_list");
    let eps = read_episodes(&d.join("episodes.bin")).unwrap();
    assert!(eps.len() >= 2, "the run saved {} episodes", eps.len());
    let out = ok(&runner()
        .arg("replay")
        .arg(&d)
        .arg("--list")
        .output()
        .unwrap());
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), eps.len(), "{out}");
    for (i, (line, e)) in lines.iter().zip(&eps).enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(words[0], format!("#{i}"), "{line}");
        assert!(line.contains(&e.label()), "{line}");
        let seed = words.iter().position(|w| *w == "seed").unwrap();
        assert_eq!(words[seed + 1], e.seed.to_string(), "{line}");
        assert_eq!(words[seed + 2], e.steps().to_string(), "{line}");
        assert_eq!(words[seed + 3], "steps", "{line}");
        assert_eq!(
            words[words.len() - 2..],
            ["success", &e.success.to_string()],
            "{line}"
        );
    }
    // Listing only reads: nothing is replayed (no verdict lines).
    assert!(!out.contains("identical"), "{out}");
}

/// `runner replay RUN --episode 0 --render GIF [--camera CAM]`; `None` (after saying why)
/// when this machine cannot render offscreen.
fn render(d: &Path, gif: &Path, camera: Option<&str>) -> Option<Output> {
    let mut c = runner();
    c.arg("replay")
        .arg(d)
        .args(["--episode", "0", "--render"])
        .arg(gif);
    if let Some(cam) = camera {
        c.args(["--camera", cam]);
    }
    let o = c.output().unwrap();
    let err = text(&o.stderr);
    if err.contains("offscreen rendering: no EGL display could be made") {
        eprintln!("skipped: rendering is unavailable here: {err}");
        return None;
    }
    Some(o)
}

fn gif_frames(path: &Path) -> Vec<Vec<u8>> {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let mut frames = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        frames.push(f.buffer.to_vec());
    }
    frames
}

#[test]
fn replay_camera_renders_from_a_known_camera_and_refuses_an_unknown_one() {
    let d = panda_run("cli_replay_camera");
    let steps = read_episodes(&d.join("episodes.bin")).unwrap()[0].steps();
    let bad = d.join("bad.gif");
    let Some(o) = render(&d, &bad, Some("nosuch")) else {
        return;
    };
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("no camera named 'nosuch'"), "{err}");
    assert!(!bad.exists() && !d.join("bad.gif.tmp").exists());

    let (task_gif, overview_gif) = (d.join("task.gif"), d.join("overview.gif"));
    let Some(o) = render(&d, &task_gif, None) else {
        return;
    };
    ok(&o);
    let o = render(&d, &overview_gif, Some("overview")).unwrap();
    let out = ok(&o);
    assert!(
        out.contains(&format!(
            "rendered {} frames to {}",
            steps + 1,
            overview_gif.display()
        )),
        "{out}"
    );
    assert!(out.contains("1 of 1 episodes identical"), "{out}");
    let (task, overview) = (gif_frames(&task_gif), gif_frames(&overview_gif));
    assert_eq!(overview.len(), steps + 1);
    assert_eq!(task.len(), overview.len());
    // Another camera, another picture of the same states.
    assert_ne!(task[0], overview[0]);
}

const SPEC: &str = "task: point_reach\nalgorithm: random\nseed: 5\nepisodes: 6\nmax_steps: 10\n\
                    eval: {every: 3, episodes: 1}\n";

#[test]
fn train_out_puts_the_run_in_the_given_folder() {
    let d = scratch("cli_train_out");
    let spec = d.join("spec.yaml");
    write(&spec, SPEC);
    let out = d.join("elsewhere/run");
    let o = runner()
        .args(["train", "--quiet"])
        .arg(&spec)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    ok(&o);
    assert!(
        text(&o.stderr).contains(&format!("done: {}", out.display())),
        "{}",
        text(&o.stderr)
    );
    let s = panda_rl::store::run_folder::Status::read(&out.join("status.json")).unwrap();
    assert_eq!(
        (s.state, s.episode),
        (panda_rl::store::run_folder::RunState::Done, 6)
    );
    for f in ["run.yaml", "train.csv", "eval.csv", "versions.json"] {
        assert!(out.join(f).exists(), "{f} is not in --out");
        assert!(!d.join(f).exists(), "{f} landed beside the spec file");
    }
    // The folder holds the spec it ran, and the spec file is untouched.
    assert_eq!(std::fs::read_to_string(&spec).unwrap(), SPEC);
    let ran = panda_rl::experiment::spec::RunSpec::load(&out.join("run.yaml")).unwrap();
    assert_eq!(
        ran,
        panda_rl::experiment::spec::RunSpec::load(&spec).unwrap()
    );
    // The same run trained in its own folder writes the same logs.
    let alone = scratch("cli_train_out_alone");
    write(&alone.join("run.yaml"), SPEC);
    train(&alone);
    assert_same_run_output(&out, &alone, "--out against the run's own folder");
}

#[test]
fn train_threads_sets_libtorch_intra_op_threads() {
    // Through the binary: a bad value is refused by name before anything is written.
    let d = scratch("cli_train_threads");
    write(&d.join("run.yaml"), SPEC);
    let o = runner()
        .args(["train", "--quiet", "--threads", "many"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("--threads"), "{}", text(&o.stderr));
    assert!(!d.join("status.json").exists());
    // In-process: the setting is this process's LibTorch thread count (0 means 1).
    panda_rl::mujoco::init().unwrap();
    for (threads, want) in [(Some(3), 3), (Some(0), 1)] {
        let run = d.join(format!("t{}", threads.unwrap_or(0)));
        let code = panda_rl::cli::train::train(&panda_rl::cli::train::TrainArgs {
            path: &d.join("run.yaml"),
            out: Some(&run),
            until: None,
            threads,
            quiet: true,
            restart: false,
        })
        .unwrap();
        assert_eq!(code, std::process::ExitCode::SUCCESS);
        assert_eq!(tch::get_num_threads(), want, "--threads {threads:?}");
        assert!(run.join("status.json").exists());
    }
}

/// Materialises the sweep file `f`, trains its variant a's runs to the end and stops variant
/// c's after episode 4 (`runner train --until 4`, exit code 3); other variants stay unstarted.
fn train_a_and_stop_c_at_episode_4(f: &Path) {
    let sweep = panda_rl::experiment::sweep::Sweep::load(f, None).unwrap();
    sweep.materialise().unwrap();
    for r in sweep.runs.iter().filter(|r| r.spec.variant == "a") {
        train(&r.dir);
    }
    for r in sweep.runs.iter().filter(|r| r.spec.variant == "c") {
        let o = runner()
            .args(["train", "--quiet", "--until", "4"])
            .arg(&r.dir)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    }
}

#[test]
fn report_on_a_partial_sweep_shows_dashes_for_runs_not_started() {
    let d = scratch("cli_report_partial");
    let f = d.join("sweep.yaml");
    write(
        &f,
        &format!(
            "name: partial\nout: {}\ntasks: [point_reach]\n\
             variants:\n  a: {{algorithm: random}}\n  b: {{algorithm: random}}\n  \
             c: {{algorithm: random}}\n\
             seeds: [0, 1]\nepisodes: 6\nmax_steps: 10\neval: {{every: 2, episodes: 1}}\n\
             report: {{baseline: a, resamples: 50}}\n",
            d.join("out").display()
        ),
    );
    // Variant a's runs train; b's are never started (their folders hold only run.yaml); c's
    // stop at episode 4 of 6: evaluated, unfinished.
    train_a_and_stop_c_at_episode_4(&f);
    let out = d.join("out");
    let o = runner().arg("report").arg(&out).output().unwrap();
    let stdout = ok(&o);
    let summary = out.join("report/summary.md");
    assert_eq!(stdout, format!("report: {}\n", summary.display()));
    let md = std::fs::read_to_string(&summary).unwrap();
    assert!(md.contains("2 of 6 runs finished."), "{md}");
    let row = |v: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| {v} | ")))
            .unwrap_or_else(|| panic!("no row for {v}:\n{md}"))
            .to_string()
    };
    let cells = |l: &str| -> Vec<String> {
        l.trim_matches('|')
            .split(" | ")
            .map(|c| c.trim().to_string())
            .collect()
    };
    let a = cells(&row("a"));
    let b = cells(&row("b"));
    // a: two seeds with numbers; b: no seed has data, so every statistic is "-".
    assert_eq!(a[1], "2", "{md}");
    assert!(a[2].parse::<f64>().is_ok() || a[2].contains('['), "{md}");
    assert_eq!(b[1], "0", "{md}");
    // c: two seeds with evaluations, none finished: counted, but no statistic from them.
    let c = cells(&row("c"));
    assert_eq!(c[1], "0 (+2 unfinished)", "{md}");
    for (v, cs) in [("b", &b), ("c", &c)] {
        for (i, x) in cs.iter().enumerate().skip(2) {
            if i == 4 {
                assert_eq!(x, "0/0", "{v}: {md}");
            } else {
                assert_eq!(x, "-", "column {i} of {v}: {md}");
            }
        }
    }
    let (h, rows) = panda_rl::store::csv::read_csv(&out.join("report/summary.csv")).unwrap();
    let col = h.iter().position(|x| x == "unfinished").unwrap();
    let unfinished = |v: &str| rows.iter().find(|r| r[1] == v).unwrap()[col].clone();
    assert_eq!(
        (unfinished("a"), unfinished("b"), unfinished("c")),
        ("0".into(), "0".into(), "2".into())
    );
    assert!(
        out.join("report/curves.csv").exists()
            && std::fs::read_to_string(out.join("report/curves.csv"))
                .unwrap()
                .lines()
                .any(|l| l.starts_with("point_reach,c,")),
        "c's evaluations are in the curves"
    );
    // b's runs have rows in scores.csv without a single score.
    let scores = std::fs::read_to_string(out.join("report/scores.csv")).unwrap();
    let b_rows: Vec<&str> = scores
        .lines()
        .filter(|l| l.starts_with("point_reach,b,"))
        .collect();
    assert_eq!(b_rows.len(), 2, "{scores}");
    for l in b_rows {
        assert!(l.split(',').skip(3).all(str::is_empty), "{l}");
    }
    for f in ["figure.png", "curves.csv", "summary.csv"] {
        assert!(out.join("report").join(f).exists(), "{f}");
    }
}

#[test]
fn train_checkpoints_and_stops_on_sighup_and_resumes_exactly() {
    use panda_rl::store::run_folder::{RunState, Status};
    let spec = "task: point_reach\nalgorithm: td3\nseed: 5\nepisodes: 40\nmax_steps: 50\n\
        eval: {every: 10, episodes: 2}\ncheckpoint_every: 2\n\
        hyperparameters: {learning_starts: 100, batch_size: 32, net_arch: [16, 16]}\n";
    let hung = scratch("cli_train_sighup");
    write(&hung.join("run.yaml"), spec);
    let mut child = runner()
        .args(["train", "--quiet"])
        .arg(&hung)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    loop {
        if Status::read(&hung.join("status.json")).is_some_and(|s| s.episode > 3) {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before SIGHUP"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    succeeds(std::process::Command::new("kill").args(["-HUP", &child.id().to_string()]));
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stderr));
    let s = Status::read(&hung.join("status.json")).unwrap();
    assert_eq!(s.state, RunState::Stopped);
    assert!(s.episode < 40, "stopped at {}", s.episode);
    train(&hung);
    let full = scratch("cli_train_sighup_full");
    write(&full.join("run.yaml"), spec);
    train(&full);
    assert_same_run_output(&full, &hung, "after SIGHUP and resume");
}

#[test]
fn publish_study_copies_finished_runs_only_and_a_study_resumes_from_the_copy() {
    let d = scratch("cli_publish_study");
    let out = d.join("out");
    let f = d.join("sweep.yaml");
    write(
        &f,
        &format!(
            "name: published\nout: {}\ntasks: [point_reach]\n\
             variants:\n  a: {{algorithm: random}}\n  c: {{algorithm: random}}\n\
             seeds: [0, 1]\nepisodes: 6\nmax_steps: 10\neval: {{every: 2, episodes: 1}}\n\
             checkpoint_every: 2\nsave_episodes: {{eval: true}}\n\
             report: {{baseline: a, resamples: 50}}\n",
            out.display()
        ),
    );
    train_a_and_stop_c_at_episode_4(&f);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/publish-study.sh");
    let publish = |dest: &Path| {
        std::process::Command::new(&script)
            .arg(&out)
            .arg(dest)
            .env("RUNNER", env!("CARGO_BIN_EXE_runner"))
            .output()
            .unwrap()
    };
    // A folder holding more than Markdown files and no sweep.yaml is not a study: untouched.
    let other = d.join("results/other");
    std::fs::create_dir_all(&other).unwrap();
    write(&other.join("PLAN.md"), "plan\n");
    write(&other.join("data.csv"), "a,b\n");
    let o = publish(&other);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("not a published study"),
        "{o:?}"
    );
    assert_eq!(std::fs::read_dir(&other).unwrap().count(), 2);
    // A study's plan is written before its first run; publishing keeps it.
    let dest = d.join("results/published");
    let plan = "# published: plan\n";
    std::fs::create_dir_all(&dest).unwrap();
    write(&dest.join("PLAN.md"), plan);
    let said = ok(&publish(&dest));
    assert_eq!(std::fs::read_to_string(dest.join("PLAN.md")).unwrap(), plan);
    assert!(said.contains("2 of 4 started runs finished"), "{said}");

    // The finished runs' readable files, nothing else; no folder for the unfinished ones.
    let mut files: Vec<String> = Vec::new();
    let mut stack = vec![dest.clone()];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap() {
            let e = e.unwrap().path();
            if e.is_dir() {
                stack.push(e);
            } else {
                let rel = e
                    .strip_prefix(&dest)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned();
                if !rel.starts_with("report/") {
                    files.push(rel);
                }
            }
        }
    }
    files.sort();
    let mut want = vec!["PLAN.md".to_string(), "sweep.yaml".to_string()];
    for s in ["seed0", "seed1"] {
        for f in [
            "eval.csv",
            "run.yaml",
            "status.json",
            "train.csv",
            "versions.json",
        ] {
            want.push(format!("point_reach/a/{s}/{f}"));
        }
    }
    want.sort();
    assert_eq!(files, want);
    for s in ["seed0", "seed1"] {
        let run = format!("point_reach/a/{s}");
        for f in ["train.csv", "eval.csv", "run.yaml"] {
            assert_eq!(
                std::fs::read(out.join(&run).join(f)).unwrap(),
                std::fs::read(dest.join(&run).join(f)).unwrap(),
                "{run}/{f}"
            );
        }
    }
    // The report as the sweep folder's (every run), and rebuilt from the copy alone: the
    // finished runs' scores are the same.
    assert_eq!(
        std::fs::read(out.join("report/summary.md")).unwrap(),
        std::fs::read(dest.join("report/summary.md")).unwrap()
    );
    let scores_of_a = |dir: &Path| -> Vec<String> {
        std::fs::read_to_string(dir.join("report/scores.csv"))
            .unwrap()
            .lines()
            .filter(|l| l.starts_with("point_reach,a,"))
            .map(str::to_string)
            .collect()
    };
    let published = scores_of_a(&dest);
    let copy = d.join("copy");
    std::fs::create_dir_all(&copy).unwrap();
    for entry in ["PLAN.md", "sweep.yaml", "point_reach"] {
        let o = std::process::Command::new("cp")
            .arg("-r")
            .arg(dest.join(entry))
            .arg(&copy)
            .output()
            .unwrap();
        ok(&o);
    }
    ok(&runner().arg("report").arg(&copy).output().unwrap());
    assert_eq!(published.len(), 2);
    assert_eq!(scores_of_a(&copy), published);

    // A new machine: the sweep resumes from the copy, skips the finished runs (their
    // train.csv, wall-clock column included, is untouched) and trains the others.
    let before: Vec<Vec<u8>> = ["seed0", "seed1"]
        .iter()
        .map(|s| std::fs::read(copy.join("point_reach/a").join(s).join("train.csv")).unwrap())
        .collect();
    ok(&runner()
        .args(["sweep", "--quiet"])
        .arg(copy.join("sweep.yaml"))
        .arg("--out")
        .arg(&copy)
        .output()
        .unwrap());
    for (s, b) in ["seed0", "seed1"].iter().zip(&before) {
        let run = copy.join("point_reach/a").join(s);
        assert_eq!(&std::fs::read(run.join("train.csv")).unwrap(), b, "{s}");
        // c had no folder in the copy: trained from the start, it is the run the old machine
        // would have finished.
        let fresh = copy.join("point_reach/c").join(s);
        assert_eq!(run_status(&fresh).unwrap().episode, 6, "{s}");
        let old = out.join("point_reach/c").join(s);
        train(&old);
        for f in ["train.csv", "eval.csv"] {
            assert_eq!(
                csv_without_wall_clock(&fresh.join(f)),
                csv_without_wall_clock(&old.join(f)),
                "{s} {f}"
            );
        }
    }
}
