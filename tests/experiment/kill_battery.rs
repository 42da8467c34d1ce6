//! The kill battery: every learner's run SIGKILLed again and again at seeded points, the first
//! inside its first checkpoint interval, then at the end of its first checkpoint, inside
//! evaluations, between a checkpoint's write and rename, and halfway through log and
//! saved-episode appends (`PANDA_RL_KILL_AT`, see `store::fault`). Each killed run is simply
//! started again until it finishes; its logs must equal an uninterrupted run's and `runner
//! replay` must verify every saved episode.

use crate::common;

use common::*;
use rand::{Rng, SeedableRng};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;

const EPISODES: u64 = 40;
const CHECKPOINT_EVERY: u64 = 10;

fn spec(algorithm: &str, hyper: &str) -> String {
    format!(
        "task: point_reach\nalgorithm: {algorithm}\nseed: 3\nepisodes: {EPISODES}\nmax_steps: 30\n\
         eval: {{every: 5, episodes: 2}}\ncheckpoint_every: {CHECKPOINT_EVERY}\n\
         save_episodes: {{train_every: 3, eval: true}}\nhyperparameters: {hyper}\n"
    )
}

const OFF_POLICY: &str = "buffer: {capacity: 5000, per: {alpha: 0.6}, \
    her: {strategy: final_future, k: 4}}, normalize: {enabled: true}";

fn learners() -> Vec<(&'static str, String)> {
    let small = |extra: &str| format!("{{{extra}, {OFF_POLICY}}}");
    vec![
        ("random", spec("random", "{}")),
        (
            "rbf_dqn",
            spec(
                "rbf_dqn",
                &small(
                    "num_centroids: 20, value_hidden: [32], location_hidden: [32], \
                     updates_per_episode: 10, batch_size: 32, learning_starts: 64",
                ),
            ),
        ),
        (
            "td3",
            spec(
                "td3",
                &small("net_arch: [32, 32], batch_size: 64, learning_starts: 200"),
            ),
        ),
        (
            "sac",
            spec(
                "sac",
                &small("net_arch: [32, 32], batch_size: 64, learning_starts: 200"),
            ),
        ),
        (
            "ppo",
            spec(
                "ppo",
                "{n_steps: 120, batch_size: 40, n_epochs: 2, pi_net: [32, 32], \
                 vf_net: [32, 32], normalize: {enabled: true}}",
            ),
        ),
        (
            "cqn",
            spec(
                "cqn",
                &small("hidden: [32, 32], batch_size: 64, learning_starts: 200, n_step: 3"),
            ),
        ),
        (
            "decqn",
            spec(
                "cqn",
                &small("preset: decqn, hidden: [32, 32], batch_size: 64, learning_starts: 200"),
            ),
        ),
    ]
}

/// The kill points of one learner's battery: two fixed ones (inside the first checkpoint
/// interval, and right after the first checkpoint's rename), then six drawn from `rng`.
fn plan(rng: &mut rand_pcg::Pcg64) -> Vec<String> {
    let mut kills = vec![
        format!("train_step:{}", rng.gen_range(1..=150)),
        "checkpoint_renamed:1".to_string(),
    ];
    let points: [(&str, u64); 7] = [
        ("train_step", 600),
        ("eval_episode", 6),
        ("checkpoint_written", 2),
        ("checkpoint_renamed", 2),
        ("append:train.csv", 15),
        ("append:eval.csv", 3),
        ("append:episodes.bin", 6),
    ];
    for _ in 0..6 {
        let (p, most) = points[rng.gen_range(0..points.len())];
        kills.push(format!("{p}:{}", rng.gen_range(1..=most)));
    }
    kills
}

/// Trains `dir` once with `kill_at`: Some(had a checkpoint when it died) if it was SIGKILLed,
/// None if it finished.
fn train_once(dir: &Path, kill_at: Option<&str>) -> Option<bool> {
    let mut cmd = runner();
    cmd.args(["train", "--quiet"]).arg(dir);
    if let Some(k) = kill_at {
        cmd.env("PANDA_RL_KILL_AT", k);
    }
    let out = cmd.output().unwrap();
    if out.status.signal() == Some(9) {
        return Some(dir.join("checkpoint.bin").exists());
    }
    assert!(
        out.status.success(),
        "{} with {kill_at:?}: {:?} {}",
        dir.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    None
}

#[test]
fn every_learner_survives_seeded_sigkills_with_the_same_bytes() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(31);
    for (name, text) in learners() {
        let kills = plan(&mut rng);
        let full = scratch(&format!("battery_{name}_full"));
        write(&full.join("run.yaml"), &text);
        train(&full);
        let d = scratch(&format!("battery_{name}_killed"));
        write(&d.join("run.yaml"), &text);
        let mut deaths = Vec::new();
        for k in &kills {
            if let Some(had_checkpoint) = train_once(&d, Some(k)) {
                deaths.push((k.clone(), had_checkpoint));
            } else {
                break;
            }
        }
        if deaths.len() == kills.len() {
            assert_eq!(train_once(&d, None), None);
        }
        eprintln!("{name}: SIGKILLed at {deaths:?} (point, checkpoint present)");
        // Deterministic runs die at the same points every time: these hold for this seed.
        assert_eq!(
            deaths.first(),
            Some(&(kills[0].clone(), false)),
            "{name}: the first kill must land before the first checkpoint ({deaths:?})"
        );
        assert!(
            deaths.len() >= 5,
            "{name}: only {} of the planned kills landed: {deaths:?}",
            deaths.len()
        );
        assert!(
            !d.join("checkpoint.none").exists(),
            "{name}: checkpoint.none outlived the first checkpoint"
        );
        assert_same_run_output(&full, &d, &format!("{name} after kills {deaths:?}"));
        let replay = runner().arg("replay").arg(&d).output().unwrap();
        assert!(
            replay.status.success(),
            "{name}: runner replay: {}{}",
            String::from_utf8_lossy(&replay.stdout),
            String::from_utf8_lossy(&replay.stderr)
        );
    }
}

/// The local backend: every run of a sweep SIGKILLed inside its first checkpoint interval (the
/// children inherit `PANDA_RL_KILL_AT`), then `runner sweep` run again finishes them all with
/// the bytes of an uninterrupted sweep.
#[test]
fn a_rerun_sweep_finishes_runs_killed_before_their_first_checkpoint() {
    let sweep = |name: &str| {
        format!(
            "name: {name}\nout: unused\ntasks: [point_reach]\nvariants:\n  r: {{algorithm: random}}\n\
             seeds: 2\nepisodes: 30\nmax_steps: 30\neval: {{every: 5, episodes: 2}}\n\
             checkpoint_every: 20\nsave_episodes: {{train_every: 4}}\n"
        )
    };
    let d = scratch("battery_sweep");
    write(&d.join("sweep.yaml"), &sweep("battery"));
    let run_sweep = |out: &str, kill_at: Option<&str>| {
        let mut c = runner();
        c.current_dir(&d).args([
            "sweep",
            "sweep.yaml",
            "--quiet",
            "--jobs",
            "2",
            "--out",
            out,
        ]);
        if let Some(k) = kill_at {
            c.env("PANDA_RL_KILL_AT", k);
        }
        c.output().unwrap()
    };
    assert!(run_sweep("full", None).status.success());
    let killed = run_sweep("killed", Some("append:eval.csv:2"));
    assert!(!killed.status.success(), "the children were not killed");
    for seed in 0..2 {
        let run = d.join(format!("killed/point_reach/r/seed{seed}"));
        assert!(run.join("checkpoint.none").exists() && !run.join("checkpoint.bin").exists());
    }
    let again = run_sweep("killed", None);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    for seed in 0..2 {
        let run = |out: &str| d.join(format!("{out}/point_reach/r/seed{seed}"));
        assert_same_run_output(&run("full"), &run("killed"), "rerun sweep");
    }
}
