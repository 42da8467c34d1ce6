//! The shipped configs and the gripper setting: the configs that claim the paper's protocol use
//! RLBench's discrete gripper; a task setting overrides the sweep's; bad values are refused
//! with the key named.

use crate::common;

use panda_rl::env::{Env, EnvConfig, Gripper};
use panda_rl::experiment::sweep::Sweep;
use std::path::Path;

fn config(name: &str) -> Sweep {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name);
    Sweep::load(&path, None).unwrap()
}

#[test]
fn paper_protocol_configs_use_the_discrete_gripper() {
    for (file, mode) in [
        ("ablation.yaml", Gripper::Discrete),
        ("baselines.yaml", Gripper::Discrete),
        ("cpu_study.yaml", Gripper::Continuous),
        ("quickstart.yaml", Gripper::Continuous),
    ] {
        let sweep = config(file);
        assert!(!sweep.runs.is_empty());
        for r in &sweep.runs {
            assert_eq!(r.spec.gripper, mode, "{file}: {}", r.dir.display());
            assert_eq!(r.spec.env_config().gripper, mode);
            assert!(r.spec.to_yaml().contains("gripper:"), "{file}");
        }
    }
}

fn parse(extra: &str) -> anyhow::Result<Sweep> {
    let text = format!(
        "name: g\nout: /tmp/unused-gripper-sweep\ntasks: [reach_target, push_button]\nseeds: 1\n\
         episodes: 2\nvariants:\n  random: {{algorithm: random}}\n{extra}"
    );
    Sweep::parse(&text, "g.yaml", Path::new("g.yaml"), None)
}

#[test]
fn task_settings_override_the_sweep_gripper_and_bad_values_are_refused() {
    let s =
        parse("gripper: discrete\ntask_settings:\n  push_button: {gripper: continuous}\n").unwrap();
    let modes: Vec<(String, Gripper)> = s
        .runs
        .iter()
        .map(|r| (r.spec.task.clone(), r.spec.gripper))
        .collect();
    assert_eq!(
        modes,
        [
            ("reach_target".to_string(), Gripper::Discrete),
            ("push_button".to_string(), Gripper::Continuous)
        ]
    );
    assert!(parse("")
        .unwrap()
        .runs
        .iter()
        .all(|r| r.spec.gripper == Gripper::Continuous));
    let e = format!("{:#}", parse("gripper: binary\n").err().unwrap());
    assert!(
        e.contains("g.yaml") && e.contains("gripper") && e.contains("discrete"),
        "{e}"
    );
}

/// Through the env: a[7] = 0.2 opens a discrete gripper fully, a continuous one to 0.024 m.
#[test]
fn the_env_applies_its_gripper_mode() {
    for (mode, target) in [(Gripper::Discrete, 0.04), (Gripper::Continuous, 0.024)] {
        let mut cfg = EnvConfig::new("open_drawer");
        cfg.gripper = mode;
        let mut env = Env::new(&cfg).unwrap();
        env.reset(0).unwrap();
        let mut a = [0.0f32; 8];
        a[7] = 0.2;
        env.step(&a).unwrap();
        let id = env
            .model()
            .id(panda_rl::mujoco::ObjType::Actuator, "gripper")
            .unwrap();
        let got = env.data().ctrl()[id];
        assert!((got - target).abs() < 1e-7, "{mode:?}: {got}");
    }
}

/// `runner tasks` says, per study task, the paper's state size beside ours, RLBench's success
/// condition and how ours differs, and the eps HER relabels with.
#[test]
fn runner_tasks_lists_paper_sizes_rlbench_conditions_and_her_eps() {
    let out = common::runner().arg("tasks").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let block = |task: &str| -> String {
        let start = text
            .find(&format!("{task}\n"))
            .unwrap_or_else(|| panic!("{text}"));
        text[start..].split("\n\n").next().unwrap().to_string()
    };
    for (task, ours, paper, eps) in [
        ("reach_target", 25, 17, "0.01"),
        ("push_button", 27, 17, "0.01"),
        ("toilet_seat_down", 32, 101, "0.1"),
        ("open_drawer", 39, 45, "0.05"),
        ("pick_and_lift", 34, 51, "0.04"),
    ] {
        let b = block(task);
        assert!(b.contains(&format!("state: ours {ours} ")), "{b}");
        assert!(b.contains(&format!("the paper's {paper}: ")), "{b}");
        assert!(b.contains("RLBench's success: "), "{b}");
        assert!(
            b.contains(&format!(
                "eps = {eps} (the success test and HER's relabelling"
            )),
            "{b}"
        );
    }
    let reach = block("reach_target");
    assert!(reach.contains("0.025 m radius") && reach.contains("ours: within eps = 0.01 m"));
    assert!(block("open_drawer").contains("moved more than 0.15 m (exactly ours)"));
}

/// Every study scene has a `task` camera framing its action, and rendering uses it by default;
/// a scene without one falls back to its first camera.
#[test]
fn every_study_scene_renders_from_its_task_camera_by_default() {
    use panda_rl::env::scene::{default_camera, TASK_CAMERA};
    use panda_rl::mujoco::ObjType;
    for task in &panda_rl::env::tasks::NAMES[..5] {
        let env = Env::new(&EnvConfig::new(task)).unwrap();
        let m = env.model();
        assert!(m.id(ObjType::Camera, TASK_CAMERA).is_ok(), "{task}");
        assert!(m.id(ObjType::Camera, "overview").is_ok(), "{task}");
        assert_eq!(default_camera(m).as_deref(), Some(TASK_CAMERA), "{task}");
    }
    let env = Env::new(&EnvConfig::new("point_reach")).unwrap();
    assert_eq!(default_camera(env.model()).as_deref(), Some("top"));
}

/// A run's folder records the placement retries its resets needed (`status.json`), and `runner
/// sweep status` shows them.
#[test]
fn runs_record_their_reset_retries() {
    let d = common::scratch("reset_retries");
    let file = d.join("s.yaml");
    common::write(
        &file,
        &format!(
            "name: r\nout: {}\ntasks: [pick_and_lift]\nseeds: 1\nepisodes: 2\nmax_steps: 5\n\
             eval: {{every: 1, episodes: 1}}\nvariants:\n  random: {{algorithm: random}}\n",
            d.join("out").display()
        ),
    );
    let out = common::runner()
        .args(["sweep", file.to_str().unwrap(), "--jobs", "1"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let status =
        std::fs::read_to_string(d.join("out/pick_and_lift/random/seed0/status.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&status).unwrap();
    assert_eq!(v["reset_retries"].as_u64(), Some(0), "{status}");
    let out = common::runner()
        .args(["sweep", "status", d.join("out").to_str().unwrap()])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&out.stdout);
    let header = table.lines().next().unwrap();
    assert!(header.trim_end().ends_with("reset retries"), "{table}");
    let row = table.lines().nth(1).unwrap();
    assert!(row.trim_end().ends_with(" 0"), "{table}");
}
