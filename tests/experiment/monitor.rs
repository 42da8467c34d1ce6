//! The collapse warning over run folders (`runner collapse-check`) and live (status.json and
//! the TensorBoard scalars agree with a replay of the run's CSVs).

use crate::common;

use common::*;
use panda_rl::experiment::collapse;
use panda_rl::experiment::monitor::read_rows;
use panda_rl::store::run_folder::RunDir;
use panda_rl::store::tensorboard::{read_events, What};
use std::path::Path;

fn write_run(dir: &Path, loss: impl Fn(u64) -> f64, success: impl Fn(u64) -> f64) {
    std::fs::create_dir_all(dir).unwrap();
    let mut train = String::from(
        "episode,env_steps,success,return,length,exploration,mean_loss,gradient_steps,wall_seconds\n",
    );
    for e in 1..=600 {
        train.push_str(&format!("{e},{e},0,0,1,0,{},1,0\n", loss(e)));
    }
    let mut eval =
        String::from("episode,env_steps,success_rate,mean_return,mean_length,wall_seconds\n");
    for e in (10..=600).step_by(10) {
        eval.push_str(&format!("{e},{e},{},0,1,0\n", success(e)));
    }
    write(&dir.join("train.csv"), &train);
    write(&dir.join("eval.csv"), &eval);
}

#[test]
fn collapse_check_counts_collapses_leads_and_false_alarms() {
    let d = scratch("collapse_check");
    let high = |e: u64| if e >= 250 { 1.0 } else { 0.0 };
    // Loss x3 from episode 301; success 1.0 from 250 to 400, then 0: a collapse, flagged at
    // the end of block 301-350, 50 episodes before the success left its peak (400).
    write_run(
        &d.join("t/v/seed0"),
        |e| if e <= 300 { 1.0 } else { 3.0 },
        |e| if (250..=400).contains(&e) { 1.0 } else { 0.0 },
    );
    // The same loss, success held: flagged without a collapse.
    write_run(
        &d.join("t/v/seed1"),
        |e| if e <= 300 { 1.0 } else { 3.0 },
        high,
    );
    // A flat loss, success held: neither.
    write_run(&d.join("t/v/seed2"), |_| 1.0, high);
    let out = succeeds(
        runner()
            .args(["collapse-check", "--factor", "2", "--factor", "4"])
            .arg(&d),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[2], "| 2 | 1 of 1 | 1 | 50 | 1 of 2 |", "{text}");
    assert_eq!(lines[3], "| 4 | 0 of 1 | 0 | - | 0 of 2 |", "{text}");
    let seed0 = format!(
        "{}/t/v/seed0: collapsed, fall 1.00, left its peak at 400; x2: 350 (x3.0), x4: -",
        d.display()
    );
    assert!(lines.contains(&seed0.as_str()), "{text}");
}

#[test]
fn status_and_events_carry_the_replayed_loss_ratio_after_a_kill_and_resume() {
    let spec = "task: point_reach\nalgorithm: rbf_dqn\nseed: 5\nepisodes: 300\nmax_steps: 10\n\
        eval: {every: 10, episodes: 1}\ncheckpoint_every: 20\n\
        save_episodes: {train_every: 0, eval: false}\n\
        hyperparameters: {num_centroids: 8, value_hidden: [16], location_hidden: [16], \
        updates_per_episode: 2, batch_size: 16, learning_starts: 16}\n";
    let d = scratch("monitor_live");
    write(&d.join("run.yaml"), spec);
    // Killed in episode 290's evaluation (after the checkpoint at 280), then resumed.
    let killed = runner()
        .args(["train", "--quiet"])
        .arg(&d)
        .env("PANDA_RL_KILL_AT", "eval_episode:29")
        .output()
        .unwrap();
    assert_eq!(
        killed.status.code(),
        None,
        "{}",
        String::from_utf8_lossy(&killed.stderr)
    );
    train(&d);
    let (train_rows, evals) = read_rows(&RunDir::new(&d)).unwrap();
    let watch = collapse::replay(2.0, &train_rows, &evals);
    let ratio = watch.ratio.expect("a block after episode 200 closed");
    let status = run_status(&d).unwrap();
    assert_eq!(status.loss_ratio, Some(ratio));
    assert_eq!(status.collapse_warning, watch.warning);
    // TensorBoard: one loss ratio per closed block, the last equal to the replay's.
    let mut ratios = Vec::new();
    for e in read_events(&d.join("tb").join("events.out.tfevents.0.panda-rl")).unwrap() {
        if let Some(What::Summary(s)) = e.what {
            for v in s.value {
                if v.tag == "point_reach/collapse/loss_ratio" {
                    ratios.push((e.step, v.simple_value));
                }
            }
        }
    }
    assert_eq!(ratios, [(250, Some(1.0)), (300, Some(ratio as f32))]);
    let mean = |a: u64, b: u64| {
        let xs: Vec<f64> = train_rows
            .iter()
            .filter(|r| (a..=b).contains(&r.0) && r.1.is_finite())
            .map(|r| r.1)
            .collect();
        xs.iter().sum::<f64>() / xs.len() as f64
    };
    let (b250, b300) = (mean(201, 250), mean(251, 300));
    assert_eq!(ratio, b300 / b250.min(b300));
}

/// A finished sweep of two random-policy runs of `episodes` episodes in a fresh folder `name`
/// (the sweep's folder is `out` in it).
fn two_random_runs(name: &str, episodes: u64) -> std::path::PathBuf {
    let d = scratch(name);
    let file = sweep_file(
        &d,
        &format!(
            "name: s\nout: OUT\ntasks: [point_reach]\nvariants:\n  r: {{algorithm: random}}\n\
             seeds: 2\nepisodes: {episodes}\nmax_steps: 5\neval: {{every: 1, episodes: 1}}\n"
        ),
    );
    succeeds(runner().args(["sweep", "--quiet"]).arg(&file));
    d
}

#[test]
fn sweep_status_shows_the_loss_ratio_and_each_warning() {
    use panda_rl::store::run_folder::{write_status, CollapseWarning};
    let d = two_random_runs("monitor_status", 2);
    let run = d.join("out/point_reach/r/seed0");
    let mut s = run_status(&run).unwrap();
    assert_eq!((s.loss_ratio, s.collapse_warning), (None, None));
    let other = run_status(&d.join("out/point_reach/r/seed1")).unwrap();
    let cpu = other.cpu_seconds.expect("a new run records its CPU time");
    // Under 18 s, for the 1.50 h below.
    assert!((0.0..18.0).contains(&cpu), "{cpu}");
    s.cpu_seconds = Some(5400.0);
    s.loss_ratio = Some(2.44);
    s.collapse_warning = Some(CollapseWarning {
        episode: 650,
        ratio: 2.26,
    });
    write_status(&RunDir::new(&run), &s).unwrap();
    let out = succeeds(runner().args(["sweep", "status"]).arg(d.join("out")));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].contains("success  loss/low  reset retries"),
        "{text}"
    );
    assert!(lines[1].ends_with("0%     x2.4!              0"), "{text}");
    assert!(lines[2].ends_with("0%         -              0"), "{text}");
    // 5400 s and the other run's few: 1.50 h.
    assert_eq!(lines[3], "2 runs: 2 done; CPU 1.50 h (2 runs)", "{text}");
    assert!(
        lines.contains(
            &"#0 point_reach r seed 0: collapse warning: the training loss of episodes 601-650 \
              is x2.3 its lowest 50-episode block while the success is high"
        ),
        "{text}"
    );
}

/// The remaining-time line: an unfinished run's episodes left at the wall seconds per episode
/// of the finished run of its task and variant.
#[test]
fn sweep_status_estimates_the_remaining_wall_time() {
    use panda_rl::store::run_folder::{write_status, RunState};
    let d = two_random_runs("monitor_remaining", 4);
    let runs = [0, 1].map(|k| d.join(format!("out/point_reach/r/seed{k}")));
    let mut done = run_status(&runs[0]).unwrap();
    done.wall_seconds = 4.0 * 900.0;
    write_status(&RunDir::new(&runs[0]), &done).unwrap();
    let mut stopped = run_status(&runs[1]).unwrap();
    (stopped.state, stopped.episode) = (RunState::Stopped, 2);
    write_status(&RunDir::new(&runs[1]), &stopped).unwrap();
    let out = succeeds(runner().args(["sweep", "status"]).arg(d.join("out")));
    let text = String::from_utf8_lossy(&out.stdout);
    // 2 episodes left at 900 s: 0.5 run-hours.
    assert!(
        text.contains(
            "\nremaining: about 0.5 run-hours of wall time for 1 run(s) (1 by finished runs of \
             their task and variant); divide by the runs at a time for hours, at least the \
             longest run's 0.5 h\n"
        ),
        "{text}"
    );
}

#[test]
fn a_checkpoint_from_before_event_files_resumes_with_a_new_one() {
    use panda_rl::store::checkpoint::Checkpoint;
    let spec = "task: point_reach\nalgorithm: random\nseed: 2\nepisodes: 20\nmax_steps: 10\n\
        eval: {every: 5, episodes: 1}\ncheckpoint_every: 10\nhyperparameters: {}\n";
    let full = scratch("monitor_old_full");
    write(&full.join("run.yaml"), spec);
    train(&full);
    let d = scratch("monitor_old");
    write(&d.join("run.yaml"), spec);
    let out = runner()
        .args(["train", "--quiet", "--until", "10"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    // As an older build left it: no tb/ and no events_len in the loop state.
    std::fs::remove_dir_all(d.join("tb")).unwrap();
    let ck_path = d.join("checkpoint.bin");
    let mut ck = Checkpoint::read(&ck_path).unwrap();
    let mut state: serde_json::Value = ck.get_json("run").unwrap();
    assert!(state["events_len"].as_u64().unwrap() > 0);
    state.as_object_mut().unwrap().remove("events_len");
    ck.put_json("run", &state);
    std::fs::write(&ck_path, ck.to_bytes()).unwrap();
    train(&d);
    let csvs = |d: &Path| ["train.csv", "eval.csv"].map(|f| csv_without_wall_clock(&d.join(f)));
    assert_eq!(csvs(&d), csvs(&full));
    // The new file holds episodes 11-20 only, as the uninterrupted run's holds them.
    let later: Vec<_> = event_scalars(&full)
        .into_iter()
        .filter(|e| e.0 > 10)
        .collect();
    assert_eq!(event_scalars(&d), later);
}
