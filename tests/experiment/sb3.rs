//! `implementation: sb3`: stable-baselines3's learners as sweep variants (issue 30, item 1).
//! The validation tests need no Python; the others need SB3's environment
//! (`scripts/setup.sh --sb3`, which scripts/test.sh runs).

use crate::common;

use common::{runner, scratch, skip_without_sb3, skip_without_slurm, succeeds, sweep_file, write};
use panda_rl::experiment::sb3_keys as keys;
use panda_rl::store::run_folder::{RunState, Session, Status};
use panda_rl::store::tensorboard::{read_events, What, EVENTS_FILE};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A small sweep: SB3 TD3 with HerReplayBuffer and SB3 PPO on point_reach.
const SWEEP: &str = "\
name: sb3_small
out: OUT
tasks: [point_reach]
seeds: 1
episodes: 6
max_steps: 20
eval: {every: 2, episodes: 2}
checkpoint_every: 2
variants:
  sb3_td3_her:
    algorithm: td3
    implementation: sb3
    hyperparameters:
      learning_starts: 20
      buffer_size: 1000
      batch_size: 32
      gamma: 0.95
      action_noise: {type: normal, sigma: 0.1}
      replay_buffer_class: HerReplayBuffer
      replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}
      policy_kwargs: {net_arch: [16, 16]}
      normalize: true
  sb3_ppo:
    algorithm: ppo
    implementation: sb3
    hyperparameters:
      n_steps: 32
      batch_size: 16
      n_epochs: 2
      policy_kwargs: {net_arch: [16, 16]}
report: {threshold: 0.8, window: 2, resamples: 100}
";

/// The run spec of one SB3 TD3+HER run (6 episodes, checkpoints every 2).
const RUN: &str = "\
task: point_reach
algorithm: td3
implementation: sb3
seed: 3
episodes: 6
max_steps: 20
eval: {every: 2, episodes: 2}
checkpoint_every: 2
hyperparameters:
  learning_starts: 20
  buffer_size: 1000
  batch_size: 32
  replay_buffer_class: HerReplayBuffer
  policy_kwargs: {net_arch: [16, 16]}
";

fn stderr_of(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(!out.status.success(), "expected a failure");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn dry_run_error(name: &str, text: &str) -> String {
    let d = scratch(name);
    let f = sweep_file(&d, text);
    stderr_of(runner().args(["sweep", "--dry-run"]).arg(&f))
}

#[test]
fn bad_sb3_hyperparameters_name_the_key_before_anything_starts() {
    let e = dry_run_error(
        "sb3_unknown_key",
        &SWEEP.replace("learning_starts: 20", "learning_start: 20"),
    );
    assert!(
        e.contains("variants.sb3_td3_her.hyperparameters.learning_start: unknown key for SB3 TD3 2.4.1 (valid: learning_rate, buffer_size, learning_starts,"),
        "{e}"
    );
    let e = dry_run_error(
        "sb3_bad_strategy",
        &SWEEP.replace(
            "goal_selection_strategy: future",
            "goal_selection_strategy: final_future",
        ),
    );
    assert!(
        e.contains("hyperparameters.replay_buffer_kwargs.goal_selection_strategy: 'final_future' is not a strategy of SB3's HerReplayBuffer (valid: future, final, episode)"),
        "{e}"
    );
    let e = dry_run_error(
        "sb3_her_starts",
        &SWEEP.replace("learning_starts: 20", "learning_starts: 5"),
    );
    assert!(
        e.contains("hyperparameters.learning_starts: is 5, below max_steps 20"),
        "{e}"
    );
    let e = dry_run_error("sb3_seed_key", &SWEEP.replace("n_epochs: 2", "seed: 2"));
    assert!(
        e.contains("variants.sb3_ppo.hyperparameters.seed: is set by the runner"),
        "{e}"
    );
    let e = dry_run_error(
        "sb3_algorithm",
        &SWEEP.replace("algorithm: ppo", "algorithm: rbf_dqn"),
    );
    assert!(e.contains("variants.sb3_ppo.algorithm: 'rbf_dqn' is not an algorithm stable-baselines3 trains here"), "{e}");
    let e = dry_run_error(
        "sb3_implementation",
        &SWEEP.replace(
            "implementation: sb3\n    hyperparameters:\n      n_steps",
            "implementation: sb4\n    hyperparameters:\n      n_steps",
        ),
    );
    assert!(e.contains("variants.sb3_ppo") && e.contains("sb4"), "{e}");
}

#[test]
fn a_missing_sb3_environment_fails_before_the_sweep_starts() {
    let d = scratch("sb3_missing_env");
    let f = sweep_file(&d, SWEEP);
    let e = stderr_of(
        runner()
            .args(["sweep", "--quiet"])
            .arg(&f)
            .env("PANDA_RL_SB3_PYTHON", d.join("no/python")),
    );
    assert!(
        e.contains("does not exist: make it with `scripts/setup.sh --sb3`"),
        "{e}"
    );
    assert!(
        !d.join("out").exists(),
        "the sweep wrote {}",
        d.join("out").display()
    );
    // `runner train` on such a run says the same before it takes the folder.
    write(&d.join("run.yaml"), RUN);
    let e = stderr_of(
        runner()
            .args(["train", "--quiet"])
            .arg(&d)
            .env("PANDA_RL_SB3_PYTHON", d.join("no/python")),
    );
    assert!(e.contains("scripts/setup.sh --sb3"), "{e}");
    assert!(!d.join("train.csv").exists() && !d.join("status.json").exists());
    // A Python without SB3 and panda_rl: the sweep's check names the fix, and so does a run.
    let e = stderr_of(
        runner()
            .args(["sweep", "--quiet"])
            .arg(&f)
            .env("PANDA_RL_SB3_PYTHON", "/usr/bin/python3"),
    );
    assert!(
        e.contains("cannot train stable-baselines3 runs")
            && e.contains("make its environment with `scripts/setup.sh --sb3`"),
        "{e}"
    );
    assert!(!d.join("out").exists());
    let e = stderr_of(
        runner()
            .args(["train", "--quiet"])
            .arg(&d)
            .env("PANDA_RL_SB3_PYTHON", "/usr/bin/python3"),
    );
    assert!(
        e.contains("could not start the SB3 trainer") && e.contains("scripts/setup.sh --sb3"),
        "{e}"
    );
    assert!(!d.join("train.lock").exists());
}

#[test]
fn the_key_table_is_the_installed_sb3s() {
    let false = skip_without_sb3() else { return };
    let check =
        panda_rl::experiment::sb3::preflight().expect("SB3's environment (scripts/setup.sh --sb3)");
    for algo in keys::ALGORITHMS {
        let installed = &check.arguments[*algo];
        let names: Vec<&str> = installed.iter().map(|(n, _)| n.as_str()).collect();
        let mut ours: Vec<&str> = keys::valid_keys(algo)
            .into_iter()
            .filter(|k| !keys::EXTRAS.contains(k))
            .collect();
        ours.extend(keys::RUNNER_SET.iter().filter(|k| names.contains(k)));
        let mut theirs = names.clone();
        ours.sort();
        theirs.sort();
        assert_eq!(ours, theirs, "{algo}: SB3's arguments");
        for (k, v) in keys::defaults(algo) {
            let Some((_, d)) = installed.iter().find(|(n, _)| n == k) else {
                continue;
            };
            let want: serde_json::Value = serde_json::to_value(&v).unwrap();
            let same = match (want.as_f64(), d.as_f64()) {
                (Some(a), Some(b)) => a == b,
                _ => want == *d || (want == serde_json::json!({}) && d.is_null()),
            };
            assert!(same, "{algo}.{k}: table default {want}, SB3's {d}");
        }
    }
}

pub(crate) fn episodes_of(csv: &Path) -> Vec<u64> {
    let (_, rows) = panda_rl::store::csv::read_csv(csv).unwrap();
    rows.iter().map(|r| r[0].parse().unwrap()).collect()
}

pub(crate) fn sessions(run: &Path) -> Vec<Session> {
    serde_json::from_slice(&std::fs::read(run.join("versions.json")).unwrap()).unwrap()
}

/// The folder holds a finished run of `episodes` episodes, every row once.
pub(crate) fn assert_finished(run: &Path, episodes: u64, every: u64) {
    let s = Status::read(&run.join("status.json")).unwrap();
    assert_eq!(
        (s.state, s.episode),
        (RunState::Done, episodes),
        "{}",
        run.display()
    );
    assert_eq!(
        episodes_of(&run.join("train.csv")),
        (1..=episodes).collect::<Vec<_>>()
    );
    let evals: Vec<u64> = (1..=episodes).filter(|e| e % every == 0).collect();
    assert_eq!(episodes_of(&run.join("eval.csv")), evals);
    assert!(!run.join("checkpoint.none").exists() && run.join("checkpoint.bin").exists());
    // TensorBoard (on by default): each training episode and evaluation once, kills and
    // resumes included, and the evaluations' values those of eval.csv.
    let events = read_events(&run.join("tb").join(EVENTS_FILE)).unwrap();
    let steps_of = |tag: &str| -> Vec<(u64, Option<f32>)> {
        let mut found = Vec::new();
        for e in &events {
            if let Some(What::Summary(s)) = &e.what {
                for v in s.value.iter().filter(|v| v.tag == tag) {
                    found.push((e.step as u64, v.simple_value));
                }
            }
        }
        found
    };
    let train_steps: Vec<u64> = steps_of("point_reach/train/return")
        .iter()
        .map(|x| x.0)
        .collect();
    assert_eq!(train_steps, (1..=episodes).collect::<Vec<_>>());
    let (header, rows) = panda_rl::store::csv::read_csv(&run.join("eval.csv")).unwrap();
    let rate = header.iter().position(|h| h == "success_rate").unwrap();
    let from_csv: Vec<(u64, Option<f32>)> = rows
        .iter()
        .map(|r| {
            (
                r[0].parse().unwrap(),
                Some(r[rate].parse::<f64>().unwrap() as f32),
            )
        })
        .collect();
    assert_eq!(steps_of("point_reach/eval/success"), from_csv);
    let s = Status::read(&run.join("status.json")).unwrap();
    assert_eq!(s.collapse_warning, None);
    assert!(!run.join("train.lock").exists());
    for s in sessions(run) {
        let py = s.versions.python.expect("the Python side's versions");
        assert_eq!(py["stable_baselines3"], keys::SB3_VERSION);
        for k in ["python", "torch", "gymnasium"] {
            assert!(!py[k].is_empty(), "{k}");
        }
    }
}

#[test]
fn an_sb3_sweep_trains_reports_and_keeps_the_run_folder_contract() {
    let false = skip_without_sb3() else { return };
    let d = scratch("sb3_sweep");
    let f = sweep_file(&d, SWEEP);
    succeeds(runner().args(["sweep", "--quiet", "--jobs", "2"]).arg(&f));
    let out = d.join("out");
    for v in ["sb3_td3_her", "sb3_ppo"] {
        let run = out.join("point_reach").join(v).join("seed0");
        assert_finished(&run, 6, 2);
        let spec = std::fs::read_to_string(run.join("run.yaml")).unwrap();
        assert!(spec.contains("implementation: sb3"), "{spec}");
    }
    let td3 = out.join("point_reach/sb3_td3_her/seed0/run.yaml");
    let spec = std::fs::read_to_string(td3).unwrap();
    // Every default is written out.
    assert!(
        spec.contains("policy_delay: 2") && spec.contains("copy_info_dict: false"),
        "{spec}"
    );
    let (_, rows) =
        panda_rl::store::csv::read_csv(&out.join("point_reach/sb3_td3_her/seed0/train.csv"))
            .unwrap();
    let grads: Vec<u64> = rows.iter().map(|r| r[7].parse().unwrap()).collect();
    assert!(
        grads.last().unwrap() > &0 && grads.windows(2).all(|w| w[0] <= w[1]),
        "{grads:?}"
    );
    succeeds(runner().arg("report").arg(&out));
    let summary = std::fs::read_to_string(out.join("report/summary.csv")).unwrap();
    assert!(
        summary.contains("sb3_td3_her") && summary.contains("sb3_ppo"),
        "{summary}"
    );
    let status = succeeds(runner().args(["sweep", "status"]).arg(&out));
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(text.contains("sb3_ppo"), "{text}");
    // The Python trainer's CPU time, its start (importing torch) included.
    let ppo = common::run_status(&out.join("point_reach/sb3_ppo/seed0")).unwrap();
    assert!(ppo.cpu_seconds.unwrap() > 0.5, "{:?}", ppo.cpu_seconds);
    // publish-study.sh copies the SB3 runs as any other, and the copy reports by itself.
    let published = d.join("published");
    succeeds(
        Command::new(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/publish-study.sh"))
            .arg(&out)
            .arg(&published)
            .env("RUNNER", env!("CARGO_BIN_EXE_runner")),
    );
    assert!(published
        .join("point_reach/sb3_ppo/seed0/versions.json")
        .exists());
    assert!(!published
        .join("point_reach/sb3_ppo/seed0/checkpoint.bin")
        .exists());
    succeeds(runner().arg("report").arg(&published));
}

/// Two SB3 TD3 variants on point_reach that differ only in the env convention, with every
/// action uniform (learning_starts above the run's steps) and an eps wide enough for successes.
const CONVENTIONS: &str = "\
name: sb3_conventions
out: OUT
tasks: [point_reach]
seeds: 1
episodes: 8
max_steps: 20
eps: 0.3
eval: {every: 4, episodes: 2}
checkpoint_every: 4
variants:
  zero_one:
    algorithm: td3
    implementation: sb3
    hyperparameters: {learning_starts: 1000, buffer_size: 1000, batch_size: 32, policy_kwargs: {net_arch: [16, 16]}}
  minus_one_zero:
    algorithm: td3
    implementation: sb3
    reward: minus_one_zero
    success_ends_episode: false
    hyperparameters: {learning_starts: 1000, buffer_size: 1000, batch_size: 32, policy_kwargs: {net_arch: [16, 16]}}
";

/// (success, return, length) of each train.csv row.
fn episode_rows(csv: &Path) -> Vec<(u8, f64, u64)> {
    let (header, rows) = panda_rl::store::csv::read_csv(csv).unwrap();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (s, r, l) = (col("success"), col("return"), col("length"));
    rows.iter()
        .map(|x| {
            (
                x[s].parse().unwrap(),
                x[r].parse().unwrap(),
                x[l].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn an_sb3_run_collects_the_rewards_and_episode_ends_its_spec_names() {
    let false = skip_without_sb3() else { return };
    let d = scratch("sb3_conventions");
    let f = sweep_file(&d, CONVENTIONS);
    succeeds(runner().args(["sweep", "--quiet", "--jobs", "2"]).arg(&f));
    let run = |v: &str| d.join("out/point_reach").join(v).join("seed0");
    // 1/0 and success ends the episode: the return is the success, and only a success ends early.
    let rows = episode_rows(&run("zero_one").join("train.csv"));
    assert!(
        rows.iter()
            .all(|&(s, r, l)| r == f64::from(s) && (l == 20 || s == 1)),
        "{rows:?}"
    );
    assert!(
        rows.iter().any(|&(_, _, l)| l < 20),
        "no success ended an episode: {rows:?}"
    );
    // -1/0 and success does not end it: every episode runs 20 steps, each failing step costs 1,
    // so a last step that succeeds leaves the return above -20 and one that fails below 0.
    let rows = episode_rows(&run("minus_one_zero").join("train.csv"));
    for &(s, r, l) in &rows {
        assert_eq!(l, 20, "{rows:?}");
        assert!(r.fract() == 0.0 && (-20.0..=0.0).contains(&r), "{rows:?}");
        assert!(if s == 1 { r > -20.0 } else { r < 0.0 }, "{rows:?}");
    }
    assert!(rows.iter().any(|&(s, _, _)| s == 1), "no success: {rows:?}");
    let (header, evals) =
        panda_rl::store::csv::read_csv(&run("minus_one_zero").join("eval.csv")).unwrap();
    let len = header.iter().position(|h| h == "mean_length").unwrap();
    assert!(evals.iter().all(|e| e[len] == "20"), "{evals:?}");
}

fn wait_for(what: &str, child: &mut std::process::Child, mut ready: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(90);
    while !ready() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before {what}"
        );
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn an_sb3_run_resumes_after_sigkill_and_stops_on_sigterm() {
    let false = skip_without_sb3() else { return };
    // The Python trainer killed in episode 3 (after the checkpoint of episode 2).
    let d = scratch("sb3_kill_python");
    write(&d.join("run.yaml"), RUN);
    let out = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .env("PANDA_RL_KILL_AT", "train_step:50")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let s = Status::read(&d.join("status.json")).unwrap();
    assert_eq!(s.state, RunState::Failed, "{s:?}");
    assert!(s.reason.unwrap().contains("its last checkpoint stands"));
    assert!(d.join("checkpoint.bin").exists() && !d.join("train.lock").exists());
    let before = episodes_of(&d.join("train.csv"));
    assert!(before.len() >= 2, "{before:?}");
    succeeds(runner().args(["train", "--quiet"]).arg(&d));
    assert_finished(&d, 6, 2);
    assert!(sessions(&d)[1].from_episode >= 2);

    // The whole process group (runner and trainer) SIGKILLed once a checkpoint exists.
    let d = scratch("sb3_kill_group");
    write(&d.join("run.yaml"), RUN);
    use std::os::unix::process::CommandExt;
    let mut child = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .process_group(0)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for("episode 3", &mut child, || {
        Status::read(&d.join("status.json")).is_some_and(|s| s.episode >= 3)
    });
    let pgid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::killpg(pgid, nix::sys::signal::Signal::SIGKILL).unwrap();
    child.wait().unwrap();
    succeeds(runner().args(["train", "--quiet"]).arg(&d));
    assert_finished(&d, 6, 2);

    // SIGTERM to `runner train`: the trainer checkpoints at the end of its episode, exit 3.
    let d = scratch("sb3_sigterm");
    write(&d.join("run.yaml"), RUN);
    let mut child = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for("episode 1", &mut child, || {
        Status::read(&d.join("status.json")).is_some_and(|s| s.episode >= 1)
    });
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let code = child.wait().unwrap().code();
    let s = Status::read(&d.join("status.json")).unwrap();
    if s.state != RunState::Done {
        assert_eq!(code, Some(3));
        assert_eq!(s.state, RunState::Stopped);
        assert_eq!(episodes_of(&d.join("train.csv")).len() as u64, s.episode);
        succeeds(runner().args(["train", "--quiet"]).arg(&d));
    }
    assert_finished(&d, 6, 2);
}

#[test]
fn a_slurm_array_task_trains_an_sb3_run() {
    let false = skip_without_sb3() else { return };
    // What the array script runs on a node: `runner sweep-task <out>/sweep.yaml --index I`.
    let d = scratch("sb3_sweep_task");
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    write(
        &out.join("sweep.yaml"),
        &SWEEP.replace("OUT", &out.display().to_string()),
    );
    succeeds(
        runner()
            .args(["sweep-task", "--index", "1"])
            .arg(out.join("sweep.yaml")),
    );
    assert_finished(&out.join("point_reach/sb3_ppo/seed0"), 6, 2);
    let log = std::fs::read_to_string(out.join("point_reach/sb3_ppo/seed0/train.log")).unwrap();
    assert!(
        log.contains("array index 1 -> point_reach sb3_ppo seed 0"),
        "{log}"
    );
}

#[test]
fn an_sb3_run_trains_as_a_real_slurm_array_task_beside_one_of_ours() {
    let false = skip_without_sb3() else { return };
    let false = skip_without_slurm() else { return };
    // SB3's Python child must find its environment inside a Slurm job as it does locally.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    succeeds(Command::new(root.join("scripts/slurm-local.sh")).arg("up"));
    let conf = Path::new(
        &std::env::var("PANDA_RL_SLURM_DIR").unwrap_or_else(|_| "/tmp/panda-rl-slurm".into()),
    )
    .join("slurm.conf");
    let d = scratch("sb3_slurm_array");
    let out = d.join("out");
    let sweep = SWEEP
        .replace("OUT", &out.display().to_string())
        .replace("name: sb3_small", "name: sb3_array");
    write(&d.join("sweep.yaml"), &sweep);
    let o = succeeds(
        runner()
            .env("SLURM_CONF", &conf)
            .args(["sweep", "--backend", "slurm", "--time", "10"])
            .arg(d.join("sweep.yaml")),
    );
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("2 in this array (--array=0-1)"), "{said}");
    let runs = ["sb3_td3_her", "sb3_ppo"].map(|v| out.join("point_reach").join(v).join("seed0"));
    let done = |r: &Path| {
        Status::read(&r.join("status.json")).is_some_and(|s| s.state == RunState::Done)
            && !r.join("train.lock").exists()
    };
    let start = Instant::now();
    while !runs.iter().all(|r| done(r)) {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the array did not finish: {:?}",
            std::fs::read_dir(out.join("slurm/logs")).map(|d| d.count())
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    for r in &runs {
        assert_finished(r, 6, 2);
    }
}
