//! The safe MuJoCo layer: loading and its errors, names, determinism, snapshots, engine errors.

use panda_rl::mujoco::{take_warnings, Data, MjError, Model, ObjType, State};
use std::sync::Mutex;

/// Tests that read the global warning buffer run one at a time.
static WARNING_LOCK: Mutex<()> = Mutex::new(());

const SCENE: &str = r#"
<mujoco model="contact_scene">
  <compiler autolimits="true" angle="radian"/>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="arm" pos="0 0 0.3">
      <joint name="hinge" type="hinge" axis="0 1 0" range="-2 2" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03"/>
      <site name="tip" pos="0.4 0 0"/>
    </body>
    <body name="box" pos="0.3 0 0.1">
      <freejoint/>
      <geom type="box" size="0.05 0.05 0.05" rgba="1 0 0 1"/>
    </body>
    <body name="ball" pos="0.1 0.02 0.4">
      <freejoint/>
      <geom type="sphere" size="0.04"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="m" joint="hinge" ctrlrange="-3 3"/>
  </actuator>
  <sensor>
    <jointpos name="hinge_pos" joint="hinge"/>
  </sensor>
  <keyframe>
    <key name="raised" qpos="0.5  0.3 0 0.1 1 0 0 0  0.1 0.02 0.4 1 0 0 0"/>
  </keyframe>
</mujoco>
"#;

fn scene() -> Model {
    Model::from_xml_str(SCENE, None, "contact_scene").expect("scene loads")
}

fn control(step: usize) -> f64 {
    // A deterministic, varied control sequence.
    let x = (step as f64 * 0.37).sin() * 2.5 + ((step * 7919) % 13) as f64 * 0.01;
    x.clamp(-3.0, 3.0)
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn model_loads_with_names_and_sizes() {
    let m = scene();
    assert_eq!(m.nq(), 1 + 7 + 7);
    assert_eq!(m.nv(), 1 + 6 + 6);
    assert_eq!(m.nu(), 1);
    let tip = m.id(ObjType::Site, "tip").unwrap();
    assert_eq!(m.name(ObjType::Site, tip).as_deref(), Some("tip"));
    let hinge = m.id(ObjType::Joint, "hinge").unwrap();
    assert_eq!(m.jnt_range(hinge), Some([-2.0, 2.0]));
    assert_eq!(m.actuator_ctrlrange(0), Some([-3.0, 3.0]));
    assert_eq!(m.timestep(), 0.002);
}

#[test]
fn unknown_name_is_an_error_naming_it() {
    let m = scene();
    let e = m.id(ObjType::Site, "nope").unwrap_err();
    assert_eq!(e.to_string(), "no site named 'nope' in model contact_scene");
    assert!(matches!(e, MjError::UnknownName { .. }));
}

#[test]
fn invalid_xml_reports_mujoco_message_and_file_name() {
    let dir = std::env::temp_dir().join(format!("panda_rl_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("broken.xml");
    std::fs::write(&path, "<mujoco><worldbody><body></worldbody></mujoco>").unwrap();
    let e = Model::from_xml_file(&path).unwrap_err().to_string();
    assert!(e.contains(&path.display().to_string()), "{e}");
    assert!(e.contains("XML_ERROR_MISMATCHED_ELEMENT"), "{e}");

    let bad_attr = r#"<mujoco><worldbody><body><joint type="hinge" range="0 1"/><geom size="0.1"/></body></worldbody></mujoco>"#;
    let e = Model::from_xml_str(bad_attr, None, "inline_model")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("cannot load MJCF inline_model:"), "{e}");
    assert!(e.contains("autolimits"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn missing_file_is_an_error_naming_the_path() {
    let e = Model::from_xml_file("/nonexistent/dir/robot.xml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "cannot load MJCF /nonexistent/dir/robot.xml: no such file"
    );
}

#[test]
fn valid_model_with_a_warning_loads_and_logs_it() {
    let _lock = WARNING_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    take_warnings();
    let xml = r#"<mujoco><size nconmax="1"/><worldbody><geom type="plane" size="3 3 .1"/>
      <body pos="0 0 0.05"><freejoint/><geom size=".1"/></body>
      <body pos="1 0 0.05"><freejoint/><geom size=".1"/></body></worldbody></mujoco>"#;
    let m = Model::from_xml_str(xml, None, "full_contacts").expect("loads despite the warning");
    assert_eq!(m.nbody(), 3);
    let w = take_warnings();
    assert!(
        w.iter()
            .any(|s| s.contains("full_contacts") && s.contains("nconmax")),
        "{w:?}"
    );
}

#[test]
fn two_datas_with_same_controls_stay_bitwise_identical() {
    let m = scene();
    let (mut a, mut b) = (Data::new(&m), Data::new(&m));
    let mut saw_contacts = false;
    for t in 0..1000 {
        a.ctrl_mut()[0] = control(t);
        b.ctrl_mut()[0] = control(t);
        a.step().unwrap();
        b.step().unwrap();
        saw_contacts |= a.ncon() > 0;
        assert_eq!(bits(a.qpos()), bits(b.qpos()), "qpos differs at step {t}");
        assert_eq!(bits(a.qvel()), bits(b.qvel()), "qvel differs at step {t}");
    }
    assert!(saw_contacts, "the scene must exercise contacts");
    assert_eq!(a.state_digest(), b.state_digest());
}

#[test]
fn snapshot_restore_replays_bit_for_bit() {
    let m = scene();
    let mut d = Data::new(&m);
    let mut snapshot: Option<State> = None;
    let mut first = Vec::new();
    for t in 0..1000 {
        if t == 300 {
            snapshot = Some(d.state());
        }
        d.ctrl_mut()[0] = control(t);
        d.step().unwrap();
        if t >= 300 {
            first.push((bits(d.qpos()), bits(d.qvel()), d.state_digest()));
        }
    }
    let snapshot = snapshot.unwrap();
    // Restore through the byte encoding to cover it as well.
    let (decoded, used) = State::from_bytes(&snapshot.to_bytes()).unwrap();
    assert_eq!(used, snapshot.to_bytes().len());
    assert_eq!(decoded, snapshot);
    // Into a fresh Data, and into the same Data that went on 700 steps past the snapshot.
    let fresh = Data::new(&m);
    for (label, mut e) in [("fresh", fresh), ("reused", d)] {
        e.set_state(&decoded).unwrap();
        assert_eq!(e.state_digest(), snapshot.digest(), "{label}");
        for (i, t) in (300..1000).enumerate() {
            e.ctrl_mut()[0] = control(t);
            e.step().unwrap();
            let now = (bits(e.qpos()), bits(e.qvel()), e.state_digest());
            assert_eq!(now, first[i], "{label}: diverged at step {t}");
        }
    }
}

#[test]
fn restoring_a_state_of_another_model_is_refused() {
    let m = scene();
    let other = Model::from_xml_str(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>",
        None,
        "other",
    )
    .unwrap();
    let s = Data::new(&other).state();
    let e = Data::new(&m).set_state(&s).unwrap_err().to_string();
    assert!(e.contains("qpos has 7 values"), "{e}");
    assert!(e.contains("needs 15"), "{e}");
}

#[test]
fn keyframe_sensor_site_and_jacobian() {
    let m = scene();
    let mut d = Data::new(&m);
    let key = m.id(ObjType::Key, "raised").unwrap();
    d.reset_keyframe(key).unwrap();
    d.forward().unwrap();
    assert_eq!(d.qpos()[0], 0.5);
    let s = m.id(ObjType::Sensor, "hinge_pos").unwrap();
    assert_eq!(d.sensor(s).unwrap(), &[0.5]);
    // The tip of a 0.4 m link rotated by 0.5 rad about +y from (0,0,0.3).
    let tip = d.site_pos(m.id(ObjType::Site, "tip").unwrap());
    assert!((tip[0] - 0.4 * 0.5f64.cos()).abs() < 1e-12);
    assert!((tip[2] - (0.3 - 0.4 * 0.5f64.sin())).abs() < 1e-12);
    let (jacp, _) = d.jac_site(m.id(ObjType::Site, "tip").unwrap()).unwrap();
    // d tip / d hinge = axis x r = (0,1,0) x (0.4 cos, 0, -0.4 sin)
    assert!((jacp[0] - (-0.4 * 0.5f64.sin())).abs() < 1e-12);
    assert!((jacp[2 * m.nv()] - (-0.4 * 0.5f64.cos())).abs() < 1e-12);
    assert!(d.reset_keyframe(5).is_err());
}

#[test]
fn mujoco_engine_error_comes_back_as_rust_error() {
    // Thirty spheres with condim 6 in a tiny scratch stack: the solver runs out of stack.
    let mut bodies = String::new();
    for i in 0..10 {
        for j in 0..3 {
            bodies += &format!(
                r#"<body pos="{} {} {}"><freejoint/><geom size="0.1" condim="6"/></body>"#,
                (i % 3) as f64 * 0.21,
                j as f64 * 0.21,
                0.15 + 0.21 * (i / 3) as f64
            );
        }
    }
    let xml = format!(
        r#"<mujoco><size nstack="20000" nconmax="500" njmax="500"/><worldbody>
        <geom type="plane" size="3 3 .1"/>{bodies}</worldbody></mujoco>"#
    );
    let m = Model::from_xml_str(&xml, None, "pile").unwrap();
    let mut d = Data::new(&m);
    let err = (0..1000).find_map(|_| d.step().err());
    assert_eq!(err, Some(MjError::Engine("Stack overflow".into())));
    // The process goes on and the data stays usable after a reset.
    d.reset();
    d.forward().unwrap();
    let e = panda_rl::mujoco::guard(|| panda_rl::mujoco::raise_error_for_test("deliberate"));
    assert_eq!(e, Err(MjError::Engine("deliberate".into())));
}

#[test]
fn set_state_leaves_exactly_the_snapshot() {
    let m = scene();
    let mut d = Data::new(&m);
    for t in 0..300 {
        d.ctrl_mut()[0] = control(t);
        d.step().unwrap();
    }
    let s = d.state();
    let mut e = Data::new(&m);
    e.set_state(&s).unwrap();
    let s2 = e.state();
    assert_eq!(s.qpos, s2.qpos);
    assert_eq!(s.qvel, s2.qvel);
    assert_eq!(s.qacc_warmstart, s2.qacc_warmstart);
    assert_eq!(s, s2);
    assert_eq!(s.digest(), e.state_digest());
}
