//! RBF-DQN through the run loop: learning on point_reach and reach_target, determinism, resume.

use crate::common;

use common::*;
use panda_rl::store::csv::read_csv;

const SMALL_RBF: &str = "{num_centroids: 50, beta: 1.0, lr: 1.0e-3, lr_location: 1.0e-4, \
    value_hidden: [64, 64], location_hidden: [64], updates_per_episode: 50, batch_size: 64, \
    learning_starts: 64, gamma: 0.95, buffer: {capacity: 100000, her: {strategy: future, k: 4}}}";

fn spec(task: &str, seed: u64, episodes: u64, extra: &str, hyper: &str) -> String {
    format!(
        "task: {task}\nalgorithm: rbf_dqn\nseed: {seed}\nepisodes: {episodes}\nmax_steps: 50\n{extra}\
         eval: {{every: 10, episodes: 10}}\ncheckpoint_every: 20\nsave_episodes: {{train_every: 25}}\n\
         hyperparameters: {hyper}\n"
    )
}

fn eval_success(dir: &std::path::Path) -> Vec<f64> {
    let (_, rows) = read_csv(&dir.join("eval.csv")).unwrap();
    rows.iter().map(|r| r[2].parse().unwrap()).collect()
}

#[test]
fn rbf_dqn_her_solves_point_reach_for_three_seeds() {
    for seed in 0..3 {
        let d = scratch(&format!("rbf_point_reach_{seed}"));
        write(
            &d.join("run.yaml"),
            &spec("point_reach", seed, 150, "", SMALL_RBF),
        );
        train(&d);
        let s = eval_success(&d);
        let last: f64 = s[s.len() - 3..].iter().sum::<f64>() / 3.0;
        assert!(
            last >= 0.9,
            "seed {seed}: greedy success of the last 3 evaluations {last} ({s:?})"
        );
        assert!(s[0] < 0.9, "seed {seed}: solved before learning ({s:?})");
    }
}

#[test]
fn rbf_dqn_her_success_climbs_on_reach_target_with_relaxed_threshold() {
    // One seed's last evaluation is a noisy 10-episode estimate: every one of three seeds must
    // climb, measured by its last three evaluations against its first five.
    for seed in 0..3 {
        let d = scratch(&format!("rbf_reach_target_{seed}"));
        write(
            &d.join("run.yaml"),
            &spec("reach_target", seed, 300, "eps: 0.05\n", SMALL_RBF),
        );
        train(&d);
        let s = eval_success(&d);
        let first: f64 = s[..5].iter().sum::<f64>() / 5.0;
        let last: f64 = s[s.len() - 3..].iter().sum::<f64>() / 3.0;
        assert!(
            last >= first + 0.3,
            "seed {seed}: success did not climb ({first} -> {last}): {s:?}"
        );
    }
}

#[test]
fn rbf_dqn_same_seed_same_logs_and_sigkill_resume_with_per_and_her() {
    let hyper =
        "{num_centroids: 20, beta: 1.0, lr: 1.0e-3, lr_location: 1.0e-4, value_hidden: [32], \
        location_hidden: [32], updates_per_episode: 20, batch_size: 32, learning_starts: 32, \
        buffer: {capacity: 5000, per: {alpha: 0.6}, her: {strategy: final_future, k: 4}}, \
        normalize: {enabled: true}}";
    let text = spec("point_reach", 5, 400, "", hyper);
    let a = scratch("rbf_same_a");
    let b = scratch("rbf_same_b");
    write(
        &a.join("run.yaml"),
        &text.replace("episodes: 400", "episodes: 60"),
    );
    write(
        &b.join("run.yaml"),
        &text.replace("episodes: 400", "episodes: 60"),
    );
    train(&a);
    train(&b);
    for f in ["train.csv", "eval.csv"] {
        assert_eq!(
            csv_without_wall_clock(&a.join(f)),
            csv_without_wall_clock(&b.join(f)),
            "{f}"
        );
    }
    let (_, rows) = read_csv(&a.join("train.csv")).unwrap();
    assert!(
        rows.iter().any(|r| !r[6].is_empty()),
        "no losses were logged"
    );
    kill_and_resume_matches("rbf_kill", &text, 30);
    let versions = std::fs::read_to_string(a.join("versions.json")).unwrap();
    assert!(versions.contains("; layers f32\""), "{versions}");
}

#[test]
fn rbf_dqn_bf16_records_its_precision_and_resumes_after_sigkill() {
    let hyper = "{num_centroids: 20, beta: 1.0, lr: 1.0e-3, lr_location: 1.0e-4, \
        value_hidden: [32], location_hidden: [32], updates_per_episode: 20, batch_size: 32, \
        learning_starts: 32, precision: bf16, buffer: {capacity: 5000, her: {strategy: future, \
        k: 4}}}";
    let text = spec("point_reach", 8, 150, "", hyper);
    kill_and_resume_matches("rbf_kill_bf16", &text, 30);
    for dir in ["rbf_kill_bf16_full", "rbf_kill_bf16_killed"] {
        let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(dir);
        let versions = std::fs::read_to_string(path.join("versions.json")).unwrap();
        assert!(versions.contains("; layers bf16\""), "{dir}: {versions}");
        assert!(versions.contains("rbf kernel "), "{dir}: {versions}");
    }
}

#[test]
fn a_stop_during_end_of_episode_updates_checkpoints_them_half_done_and_resumes_exactly() {
    // Ten-step episodes followed by 3000 tiny updates: a stop request almost surely lands
    // among the updates.
    let hyper = "{num_centroids: 8, value_hidden: [16], location_hidden: [16], \
        updates_per_episode: 3000, batch_size: 16, learning_starts: 16, \
        buffer: {capacity: 2000, per: {}, her: {strategy: future}}}";
    let text = format!(
        "task: point_reach\nalgorithm: rbf_dqn\nseed: 2\nepisodes: 6\nmax_steps: 10\n\
         eval: {{every: 2, episodes: 2}}\ncheckpoint_every: 100\nhyperparameters: {hyper}\n"
    );
    let full = scratch("rbf_midupdate_full");
    write(&full.join("run.yaml"), &text);
    train(&full);
    let d = scratch("rbf_midupdate_stopped");
    write(&d.join("run.yaml"), &text);
    let mut child = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status = || panda_rl::store::run_folder::Status::read(&d.join("status.json"));
    while status().is_none_or(|s| s.episode < 2) {
        assert!(child.try_wait().unwrap().is_none(), "run ended too early");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    std::thread::sleep(std::time::Duration::from_millis(50));
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    assert_eq!(child.wait().unwrap().code(), Some(3));
    let ck = panda_rl::store::checkpoint::Checkpoint::read(&d.join("checkpoint.bin")).unwrap();
    let counters: serde_json::Value = ck.get_json("agent.counters").unwrap();
    let pending = counters["pending_updates"].as_u64().unwrap();
    assert!(
        pending > 0 && pending < 3000,
        "the stop did not land among the updates ({pending})"
    );
    let run: serde_json::Value = ck.get_json("run").unwrap();
    assert!(run["unfinished"].is_object());
    train(&d);
    assert_same_run_output(&full, &d, "resumed run");
}

#[test]
fn the_blas_thread_count_in_the_environment_does_not_change_the_bytes() {
    // Layers wide enough that OpenBLAS would split the products across threads.
    let hyper = "{num_centroids: 20, value_hidden: [256, 256], location_hidden: [256], \
        updates_per_episode: 10, batch_size: 256, learning_starts: 256, \
        buffer: {capacity: 5000}}";
    let text = spec("point_reach", 4, 8, "", hyper);
    let mut logs = Vec::new();
    for (name, threads) in [
        ("blas_unset", None),
        ("blas_2", Some("2")),
        ("blas_3", Some("3")),
    ] {
        let d = scratch(name);
        write(&d.join("run.yaml"), &text);
        let mut cmd = runner();
        cmd.args(["train", "--quiet"]).arg(&d);
        cmd.env_remove("OPENBLAS_NUM_THREADS")
            .env_remove("OMP_NUM_THREADS");
        if let Some(n) = threads {
            cmd.env("OPENBLAS_NUM_THREADS", n).env("OMP_NUM_THREADS", n);
        }
        succeeds(&mut cmd);
        let versions = std::fs::read_to_string(d.join("versions.json")).unwrap();
        assert!(versions.contains("; blas threads 1;"), "{name}: {versions}");
        logs.push(csv_without_wall_clock(&d.join("train.csv")));
    }
    assert!(logs[0]
        .lines()
        .any(|l| !l.split(',').nth(6).unwrap_or("").is_empty()));
    assert_eq!(
        logs[0], logs[1],
        "OPENBLAS_NUM_THREADS=2 changed the training log"
    );
    assert_eq!(
        logs[0], logs[2],
        "OPENBLAS_NUM_THREADS=3 changed the training log"
    );
}
