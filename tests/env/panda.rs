//! The Panda model and its action interface: forward kinematics against the reference poses,
//! joint-velocity tracking, joint limits, gravity compensation, the gripper mapping.

use panda_rl::env::mjcf_dir;
use panda_rl::env::panda::{
    down_orientation, Panda, CONTROL_PERIOD, FINGER_MAX, HOME, SUBSTEPS, VELOCITY_FRACTION,
    VELOCITY_LIMITS,
};
use panda_rl::mujoco::{Data, Model, ObjType};
use panda_rl::rng;
use rand::Rng as _;

fn robot() -> (Model, Panda, Data) {
    let model = Model::from_xml_file(mjcf_dir().join("panda.xml")).expect("panda.xml loads");
    let panda = Panda::new(&model).expect("robot found");
    let data = Data::new(&model);
    (model, panda, data)
}

/// One action: controls, then the physics substeps (what `Env::step` does).
fn act(panda: &mut Panda, data: &mut Data, action: &[f64; 8]) {
    panda.apply_action(data, action, None).unwrap();
    for _ in 0..SUBSTEPS {
        data.step().unwrap();
    }
    data.kinematics().unwrap();
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

// The check poses are given with truncated constants; they are used exactly as published.
#[allow(clippy::approx_constant)]
#[test]
fn forward_kinematics_matches_the_reference_poses_within_1mm() {
    let (model, panda, mut data) = robot();
    let flange = model.id(ObjType::Site, "flange").unwrap();
    let cases: [([f64; 7], [f64; 3], bool); 3] = [
        ([0.0; 7], [0.088, 0.0, 0.8226], true),
        (
            [0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853],
            [0.5545, 0.0, 0.5211],
            true,
        ),
        (HOME, [0.3069, 0.0, 0.4869], true),
    ];
    for (q, tcp, down) in cases {
        panda.set_configuration(&mut data, &q, FINGER_MAX);
        data.forward().unwrap();
        let got = panda.tcp_pos(&data);
        assert!(
            dist(got, tcp) < 1e-3,
            "q {q:?}: TCP {got:?}, expected {tcp:?}"
        );
        if down {
            let m = panda.tcp_mat(&data);
            // Hand z axis (third column) points down.
            assert!(
                (m[8] + 1.0).abs() < 1e-3,
                "q {q:?}: hand z = {:?}",
                [m[2], m[5], m[8]]
            );
        }
    }
    panda.set_configuration(&mut data, &[0.0; 7], FINGER_MAX);
    data.forward().unwrap();
    assert!(dist(data.site_pos(flange), [0.088, 0.0, 0.926]) < 1e-3);
    // The home orientation is the yaw-0 downward orientation used by oracles and pre-grasps.
    panda.set_home(&mut data);
    data.forward().unwrap();
    let m = panda.tcp_mat(&data);
    for (a, b) in m.iter().zip(down_orientation(0.0)) {
        assert!((a - b).abs() < 1e-6, "{m:?}");
    }
}

#[test]
fn model_has_the_published_limits_and_masses() {
    let (model, panda, _) = robot();
    let ranges = panda.joint_ranges();
    assert_eq!(ranges[3], [-3.0718, -0.0698]);
    assert_eq!(ranges[5], [-0.0175, 3.7525]);
    let total: f64 = (1..model.nbody()).map(|b| model.body_mass(b)).sum();
    // link0..link7 + hand + two fingers as published.
    let published = 0.629769
        + 4.970684
        + 0.646926
        + 3.228604
        + 3.587895
        + 1.225946
        + 1.666555
        + 0.735522
        + 0.73
        + 0.03;
    assert!((total - published).abs() < 1e-9, "{total}");
    for (i, limit) in VELOCITY_LIMITS.iter().enumerate() {
        assert_eq!(model.actuator_ctrlrange(i), Some([-limit, *limit]));
    }
    assert_eq!(model.timestep() * SUBSTEPS as f64, CONTROL_PERIOD);
}

#[test]
fn gravity_compensation_holds_the_arm_still() {
    let (_, mut panda, mut data) = robot();
    panda.set_home(&mut data);
    data.forward().unwrap();
    for _ in 0..40 {
        act(&mut panda, &mut data, &[0.0; 8]);
    }
    let q = panda.joint_pos(&data);
    for i in 0..7 {
        assert!(
            (q[i] - HOME[i]).abs() < 1e-5,
            "joint {} drifted to {}",
            i + 1,
            q[i]
        );
    }
}

/// Tolerance: from rest, after the first action (0.05 s) every commanded joint velocity is
/// tracked within 0.02 rad/s (under 2% of the largest command) and the other joints move
/// slower than 0.03 rad/s.
#[test]
fn commanded_joint_velocities_are_tracked_in_free_space() {
    let (_, mut panda, mut data) = robot();
    let mut worst = (0.0f64, 0.0f64);
    for joint in 0..7 {
        for a in [1.0, -0.5, 0.25] {
            panda.set_home(&mut data);
            data.forward().unwrap();
            let mut action = [0.0; 8];
            action[joint] = a;
            action[7] = 1.0;
            let target = a * VELOCITY_FRACTION * VELOCITY_LIMITS[joint];
            for k in 0..6 {
                act(&mut panda, &mut data, &action);
                if k == 0 {
                    continue;
                }
                let v = panda.joint_vel(&data);
                let err = (v[joint] - target).abs();
                let other = (0..7)
                    .filter(|&i| i != joint)
                    .map(|i| v[i].abs())
                    .fold(0.0, f64::max);
                worst = (worst.0.max(err), worst.1.max(other));
                assert!(
                    err < 0.02,
                    "joint {}: v {} for target {target}",
                    joint + 1,
                    v[joint]
                );
                assert!(
                    other < 0.03,
                    "joint {} commanded, others move at {other}",
                    joint + 1
                );
            }
        }
    }
    println!(
        "worst tracking error {:.4} rad/s, worst cross-motion {:.4} rad/s",
        worst.0, worst.1
    );
}

#[test]
fn velocity_servos_are_stable_from_random_poses_and_kicks() {
    let (_, mut panda, mut data) = robot();
    let mut rng = rng::stream(3, "servo_test", 0);
    let ranges = panda.joint_ranges();
    let mut tested = 0;
    while tested < 100 {
        let mut q: [f64; 7] = std::array::from_fn(|i| rng.gen_range(ranges[i][0]..ranges[i][1]));
        if tested % 3 == 0 {
            // Joints 1 and 3 aligned: the lightest mode of the arm.
            q[1] = 0.0;
            q[3] = -0.1;
        }
        panda.set_configuration(&mut data, &q, 0.02);
        data.forward().unwrap();
        if data.ncon() > 0 {
            continue; // the pose touches the floor or table
        }
        for (i, v) in data.qvel_mut().iter_mut().take(7).enumerate() {
            *v = rng.gen_range(-1.0..1.0) * VELOCITY_LIMITS[i] * 0.5;
        }
        for _ in 0..10 {
            act(&mut panda, &mut data, &[0.0; 8]);
        }
        let v = panda.joint_vel(&data);
        let peak = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(
            peak < 1e-3,
            "pose {q:?}: still moving at {peak} rad/s after 0.5 s"
        );
        tested += 1;
    }
}

/// Joint limits hold within this (rad): the command cap near limits stops the joints, and the
/// soft MuJoCo limit absorbs the rest (measured: 3e-4 at full speed, 9e-4 under random actions).
const LIMIT_TOLERANCE: f64 = 2e-3;

#[test]
fn joint_limits_hold_under_full_speed_commands() {
    let (_, mut panda, mut data) = robot();
    let ranges = panda.joint_ranges();
    let mut worst = 0.0f64;
    for joint in 0..7 {
        for dir in [1.0, -1.0] {
            panda.set_home(&mut data);
            data.forward().unwrap();
            let mut action = [0.0; 8];
            action[joint] = dir;
            for _ in 0..120 {
                act(&mut panda, &mut data, &action);
                let q = panda.joint_pos(&data)[joint];
                let [lo, hi] = ranges[joint];
                let excess = (lo - q).max(q - hi).max(0.0);
                worst = worst.max(excess);
                assert!(
                    excess < LIMIT_TOLERANCE,
                    "joint {} at {q}, range [{lo}, {hi}]",
                    joint + 1
                );
            }
            let q = panda.joint_pos(&data)[joint];
            let limit = if dir > 0.0 {
                ranges[joint][1]
            } else {
                ranges[joint][0]
            };
            assert!(
                (q - limit).abs() < 0.01,
                "joint {} stopped at {q}, limit {limit}",
                joint + 1
            );
        }
    }
    // Random actions for a long time.
    let mut rng = rng::stream(5, "limit_test", 0);
    panda.set_home(&mut data);
    data.forward().unwrap();
    for _ in 0..600 {
        let a: [f64; 8] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        act(&mut panda, &mut data, &a);
        let q = panda.joint_pos(&data);
        for i in 0..7 {
            let excess = (ranges[i][0] - q[i]).max(q[i] - ranges[i][1]).max(0.0);
            worst = worst.max(excess);
            assert!(excess < LIMIT_TOLERANCE, "joint {} at {}", i + 1, q[i]);
        }
    }
    println!("largest excursion beyond a joint limit: {worst:.2e} rad");
}

#[test]
fn gripper_action_maps_to_finger_opening() {
    let (_, mut panda, mut data) = robot();
    for (a, opening) in [(-1.0, 0.0), (0.0, 0.02), (1.0, 0.04), (0.5, 0.03)] {
        panda.set_home(&mut data);
        data.forward().unwrap();
        let mut action = [0.0; 8];
        action[7] = a;
        for _ in 0..20 {
            act(&mut panda, &mut data, &action);
        }
        let got = panda.finger_opening(&data);
        assert!((got - opening).abs() < 1e-3, "a7 = {a}: opening {got}");
        let q = data.qpos();
        let (l, r) = (q[7], q[8]);
        assert!((l - r).abs() < 1e-4, "fingers not coupled: {l} vs {r}");
    }
}

/// RLBench's discrete gripper: the value (a[7] + 1) / 2 at or above 0.5 opens fully, below it
/// closes; the continuous mode (same inputs) gives the proportional opening.
#[test]
fn discrete_gripper_opens_fully_or_closes() {
    use panda_rl::env::Gripper;
    for (mode, cases) in [
        (
            Gripper::Discrete,
            [
                (-1.0, 0.0),
                (-0.02, 0.0),
                (0.0, 0.04),
                (0.3, 0.04),
                (1.0, 0.04),
            ],
        ),
        (
            Gripper::Continuous,
            [
                (-1.0, 0.0),
                (-0.5, 0.01),
                (0.0, 0.02),
                (0.3, 0.026),
                (1.0, 0.04),
            ],
        ),
    ] {
        let (model, panda, mut data) = robot();
        let mut panda = panda.with_gripper(mode);
        let gripper = model.id(ObjType::Actuator, "gripper").unwrap();
        for (a, opening) in cases {
            panda.set_home(&mut data);
            data.forward().unwrap();
            let mut action = [0.0; 8];
            action[7] = a;
            act(&mut panda, &mut data, &action);
            assert!(
                (data.ctrl()[gripper] - opening).abs() < 1e-12,
                "{mode:?}, a7 = {a}: target {}",
                data.ctrl()[gripper]
            );
            for _ in 0..20 {
                act(&mut panda, &mut data, &action);
            }
            let got = panda.finger_opening(&data);
            assert!(
                (got - opening).abs() < 1e-3,
                "{mode:?}, a7 = {a}: opening {got}"
            );
        }
    }
}

#[test]
fn a_scene_with_another_timestep_is_refused() {
    let xml = std::fs::read_to_string(mjcf_dir().join("panda.xml")).unwrap();
    let xml = xml.replace("timestep=\"0.002\"", "timestep=\"0.004\"");
    let model = Model::from_xml_str(&xml, Some(&mjcf_dir()), "panda_4ms").unwrap();
    let e = Panda::new(&model).err().expect("refused").to_string();
    assert!(
        e.contains("panda_4ms") && e.contains("0.004") && e.contains("25 substeps"),
        "{e}"
    );
}
