//! Task-specific probes of the Panda tasks through the env API: scripted TCP motions that check
//! each task's physics and success detector (push_button, toilet_seat_down, open_drawer,
//! pick_and_lift).

use crate::common;

use common::task_env::*;
use panda_rl::env::oracle::Oracle;
use panda_rl::env::{scene, Env, EnvConfig, GoalObs, Step};
use panda_rl::rng;
use rand::Rng as _;

mod push_button {
    use super::*;
    use panda_rl::env::control::TcpController;
    use panda_rl::env::panda::down_orientation;
    use panda_rl::env::tasks::push_button::{
        PushButton, PAD_REACH, PRESSED_FLAG, PRESS_POINT_HEIGHT,
    };
    use panda_rl::mujoco::ObjType;

    /// Drives the TCP to `offset` from the cap top (at rest) with the given gripper command;
    /// returns the last step.
    fn probe(seed: u64, offset: [f64; 3], gripper: f32, steps: usize) -> (Env, Step) {
        let mut env = env("push_button");
        env.reset(seed).unwrap();
        let mut ctl = TcpController::new(env.model()).unwrap();
        let base = scene::mocap_of(env.model(), "button_base").unwrap();
        let top = PushButton::cap_top(env.data(), base);
        let mut last = None;
        for k in 0..steps {
            // Approach from above, then descend.
            let above = if k < steps / 2 { 0.06 } else { 0.0 };
            let p = [
                top[0] + offset[0],
                top[1] + offset[1],
                top[2] + offset[2] + above,
            ];
            let speed = if k < steps / 2 { 0.3 } else { 0.05 };
            let mut a = ctl
                .move_tcp(
                    env.data(),
                    p,
                    down_orientation(0.0),
                    speed,
                    f64::from(gripper),
                )
                .unwrap();
            a[7] = gripper;
            let s = env.step(&a).unwrap();
            check_step(&env, &s);
            let done = s.terminated;
            last = Some(s);
            if done {
                break;
            }
        }
        (env, last.unwrap())
    }

    fn depth(env: &Env) -> f32 {
        env.observe().observation[22]
    }

    /// Resting the closed fingers on the cap puts the TCP within 1 cm of the press point, yet
    /// it is not a press: the goal test says no, as the detector does.
    #[test]
    fn resting_on_the_cap_is_not_success() {
        let (env, s) = probe(2, [0.0, 0.0, PAD_REACH - 0.001], -1.0, 80);
        assert!(!s.success);
        let d = depth(&env);
        assert!(d < 0.003, "travel {d}");
        let m = env.model();
        let cap = m.id(ObjType::Geom, "button_cap").unwrap();
        let pads = [
            m.id(ObjType::Geom, "pad_left").unwrap(),
            m.id(ObjType::Geom, "pad_right").unwrap(),
        ];
        let touching = env.data().contacts().any(|c| {
            (c.geom1 == cap && pads.contains(&c.geom2))
                || (c.geom2 == cap && pads.contains(&c.geom1))
        });
        assert!(touching, "the pads should rest on the cap");
        let ag = &s.obs.achieved_goal;
        let dg = &s.obs.desired_goal;
        let tcp_gap: f32 = (0..3).map(|i| (ag[i] - dg[i]).powi(2)).sum::<f32>().sqrt();
        assert!(tcp_gap < 0.01, "TCP {tcp_gap} m from the press point");
        assert_eq!(ag[3], 0.0);
    }

    /// A press with one finger of the open gripper, 4.4 cm beside the press point, is success.
    #[test]
    fn an_off_centre_press_with_one_finger_is_success() {
        // Hand y is world -y at yaw 0; the left pad's centre is 44 mm from the TCP along it.
        let (env, s) = probe(2, [0.0, 0.044, PAD_REACH - 0.008], 1.0, 120);
        assert!(s.success, "travel {}", depth(&env));
        let tcp = env.observe().observation[15..18].to_vec();
        let g = &s.obs.desired_goal;
        let gap: f32 = (0..3).map(|i| (tcp[i] - g[i]).powi(2)).sum::<f32>().sqrt();
        assert!(gap > 0.03, "TCP only {gap} m from the press point");
        assert_eq!(s.obs.achieved_goal, s.obs.desired_goal);
    }

    #[test]
    fn desired_goal_is_the_press_point_with_the_flag_set() {
        let mut env = env("push_button");
        let o = env.reset(9).unwrap();
        let base = env.model().id(ObjType::Body, "button_base").unwrap();
        let b = env.data().body_pos(base);
        let cap = [b[0] as f32, b[1] as f32, (b[2] + 0.05) as f32];
        assert_eq!(o.desired_goal[..2], cap[..2]);
        let h = (o.desired_goal[2] - cap[2]) as f64;
        assert!((h - (PRESS_POINT_HEIGHT - 0.05)).abs() < 1e-6, "{h}");
        assert_eq!(o.desired_goal[3], PRESSED_FLAG);
        assert_eq!(o.achieved_goal[3], 0.0);
        let mut cfg = EnvConfig::new("push_button");
        cfg.eps = Some(0.1);
        let e = Env::new(&cfg).err().unwrap().to_string();
        assert!(e.contains("eps must be below 0.1"), "{e}");
    }
}

mod toilet_seat_down {
    use super::*;
    use panda_rl::env::tasks::toilet_seat_down::{BALANCE, LID_UP};

    /// Starts the episode of `seed` with the lid at `angle`, at rest.
    fn with_lid_at(seed: u64, angle: f64) -> Env {
        let mut env = env("toilet_seat_down");
        env.reset(seed).unwrap();
        let mut s = env.sim_state();
        s.qpos[qpos_of(&env, "lid")] = angle;
        env.restore_sim_state(&s).unwrap();
        env
    }

    #[test]
    fn the_lid_falls_closed_by_itself_past_the_balance_point() {
        let mut env = with_lid_at(1, BALANCE - 0.05);
        let mut closed_at = None;
        for k in 0..40 {
            let s = env.step(&hold(-1.0)).unwrap();
            check_step(&env, &s);
            if s.success {
                closed_at = Some(k + 1);
                break;
            }
        }
        let k = closed_at.expect("the lid did not close");
        println!("lid released 0.05 rad past the balance point closed after {k} steps");
        // It stays closed, resting on its stop.
        for _ in 0..20 {
            let s = env.step(&hold(-1.0)).unwrap();
            check_step(&env, &s);
            assert!(s.success);
        }
        let lid = env.observe().achieved_goal[0];
        assert!(lid.abs() < 0.01, "the lid rests at {lid}");
    }

    #[test]
    fn the_lid_stays_up_before_the_balance_point() {
        for start in [LID_UP, BALANCE + 0.05] {
            let mut env = with_lid_at(1, start);
            for _ in 0..40 {
                let s = env.step(&hold(-1.0)).unwrap();
                check_step(&env, &s);
                assert!(!s.success);
            }
            let lid = f64::from(env.observe().achieved_goal[0]);
            assert!(
                (lid - LID_UP).abs() < 0.01,
                "from {start} the lid went to {lid}"
            );
        }
    }

    #[test]
    fn goal_is_the_closed_lid() {
        let mut env = env("toilet_seat_down");
        let o = env.reset(5).unwrap();
        assert_eq!(o.desired_goal, vec![0.0]);
        assert!((f64::from(o.achieved_goal[0]) - LID_UP).abs() < 1e-3);
        assert_eq!(o.observation[29], o.achieved_goal[0]);
    }
}

mod open_drawer {
    use super::*;
    use panda_rl::env::tasks::open_drawer::OPEN_TRAVEL;

    /// The oracle's pull with `a[7]` replaced by `gripper` (continuous: finger opening
    /// (a7 + 1) / 2 * 4 cm): the largest bottom-drawer travel over a 200-step episode.
    fn pull_with(seed: u64, gripper: f32) -> f32 {
        let mut env = env("open_drawer");
        let mut oracle = Oracle::for_task("open_drawer").unwrap();
        env.reset(seed).unwrap();
        let mut most = 0.0f32;
        loop {
            let mut a = oracle.act(&env);
            a[7] = gripper;
            let s = env.step(&a).unwrap();
            most = most.max(s.obs.achieved_goal[0]);
            if s.terminated || s.truncated {
                return most;
            }
        }
    }

    /// Only a held handle opens the drawer: the oracle's pull with the fingers commanded open
    /// (several openings, from barely open to fully open) stays below RLBench's 0.15 m, with
    /// them closed it succeeds.
    #[test]
    fn open_fingers_do_not_open_the_drawer() {
        for seed in 0..6 {
            for a7 in [-0.6f32, -0.3, 0.0, 0.5, 1.0] {
                let travel = pull_with(seed, a7);
                assert!(
                    f64::from(travel) < OPEN_TRAVEL,
                    "seed {seed}: fingers at {} mm opened the drawer {travel} m",
                    20.0 * (a7 + 1.0)
                );
            }
            assert!(
                f64::from(pull_with(seed, -1.0)) > OPEN_TRAVEL,
                "seed {seed}"
            );
        }
    }

    #[test]
    fn the_pre_grasp_holds_the_handle_on_every_reset() {
        let mut env = env("open_drawer");
        for seed in 0..100 {
            let o = env.reset(seed).unwrap();
            assert_eq!(env.steps(), 0);
            assert_eq!(
                env.data().time(),
                0.0,
                "settling is not part of the episode"
            );
            assert!(
                pads_touch(&env, "drawer_bottom_handle"),
                "seed {seed}: handle not held"
            );
            assert!(
                o.achieved_goal[0].abs() < 2e-3,
                "seed {seed}: drawer at {:?}",
                o.achieved_goal
            );
            assert!(!env.detect_success());
        }
    }

    #[test]
    fn the_held_drawer_stays_put_when_the_arm_holds_still() {
        let mut env = env("open_drawer");
        for seed in [3, 4] {
            env.reset(seed).unwrap();
            for _ in 0..60 {
                let st = env.step(&hold(-1.0)).unwrap();
                check_step(&env, &st);
                let bottom = st.obs.observation[29];
                assert!(
                    bottom.abs() < 1e-3,
                    "seed {seed}: bottom drawer moved to {bottom}"
                );
            }
        }
    }

    /// With the arm parked at home, drawers pushed open at 0.3 m/s stop within a few
    /// centimetres and then do not move at all.
    #[test]
    fn the_drawers_stay_put_when_nothing_pulls_them() {
        let mut env = env("open_drawer");
        env.reset(3).unwrap();
        let mut s = env.sim_state();
        s.qpos[..7].copy_from_slice(&panda_rl::env::panda::HOME);
        s.qpos[7..9].fill(0.04);
        s.qvel[..9].fill(0.0);
        let m = env.model();
        for name in ["drawer_bottom", "drawer_middle", "drawer_top"] {
            let j = m.id(panda_rl::mujoco::ObjType::Joint, name).unwrap();
            s.qpos[m.jnt_qposadr(j)] = 0.08;
            s.qvel[m.jnt_dofadr(j)] = 0.3;
        }
        env.restore_sim_state(&s).unwrap();
        let mut stopped = None;
        for k in 0..60 {
            let st = env.step(&hold(1.0)).unwrap();
            check_step(&env, &st);
            let drawers = st.obs.observation[29..32].to_vec();
            if k == 10 {
                stopped = Some(drawers.clone());
            }
            if let Some(at) = &stopped {
                for (i, (now, then)) in drawers.iter().zip(at).enumerate() {
                    assert!(*then > 0.08 && *then < 0.12, "drawer {i} slid to {then}");
                    assert_eq!(now, then, "drawer {i} crept from {then} to {now}");
                }
            }
        }
        let o = env.observe();
        for v in &o.observation[32..35] {
            assert!(
                v.abs() < 1e-6,
                "drawer velocities {:?}",
                &o.observation[32..35]
            );
        }
    }

    #[test]
    fn the_agent_can_let_go() {
        let mut env = env("open_drawer");
        env.reset(8).unwrap();
        for _ in 0..10 {
            env.step(&hold(1.0)).unwrap();
        }
        assert!(!pads_touch(&env, "drawer_bottom_handle"));
        let opening = env.observe().observation[14];
        assert!(opening > 0.035, "fingers at {opening}");
    }

    #[test]
    fn goal_is_the_fully_open_drawer() {
        let mut env = env("open_drawer");
        let o = env.reset(5).unwrap();
        assert_eq!(o.desired_goal, vec![0.2]);
        assert_eq!(o.observation[29], o.achieved_goal[0]);
        assert_eq!(env.info().eps, 0.05);
    }
}

mod pick_and_lift {
    use super::*;
    use panda_rl::env::control::TcpController;

    fn offset(o: &GoalObs) -> [f32; 3] {
        // block_pos - tcp_pos
        std::array::from_fn(|i| o.observation[22 + i] - o.observation[15 + i])
    }

    fn norm(v: [f32; 3]) -> f32 {
        v.iter().map(|x| x * x).sum::<f32>().sqrt()
    }

    #[test]
    fn the_pre_grasp_holds_the_block_on_every_reset() {
        let mut env = env("pick_and_lift");
        for seed in 0..100 {
            let o = env.reset(seed).unwrap();
            assert_eq!(env.steps(), 0);
            assert_eq!(env.data().time(), 0.0);
            assert_eq!(o.observation[29], 1.0, "seed {seed}: block not held");
            assert!(pads_touch(&env, "block"));
            assert!(
                norm(offset(&o)) < 0.01,
                "seed {seed}: block {:?} from the TCP",
                offset(&o)
            );
            assert_eq!(o.achieved_goal[3], 1.0);
            assert_eq!(&o.achieved_goal[..3], &o.observation[22..25]);
        }
    }

    /// No sag under the payload: with a zero velocity command the held block's height changes by
    /// at most 1 mm over 200 steps (10 s), from many grasp poses. Velocity servos alone drift at
    /// about torque / kv under the block's weight; the env compensates the held payload.
    #[test]
    fn a_held_block_does_not_sag_under_zero_velocity_commands() {
        let mut env = env("pick_and_lift");
        let mut worst = 0.0f32;
        for seed in 0..10 {
            // Lift the block 15 cm and stop there.
            env.reset(seed).unwrap();
            let mut ctl = TcpController::new(env.model()).unwrap();
            let rot = ctl.panda().tcp_mat(env.data());
            let p = ctl.panda().tcp_pos(env.data());
            let above = [p[0], p[1], p[2] + 0.15];
            for k in 0..60 {
                let speed = if k < 40 { 0.2 } else { 0.0 };
                let a = ctl.move_tcp(env.data(), above, rot, speed, -1.0).unwrap();
                env.step(&a).unwrap();
            }
            let z0 = env.observe().observation[24];
            let mut a = vec![0.0f32; 8];
            a[7] = -1.0;
            for _ in 0..200 {
                let s = env.step(&a).unwrap();
                assert_eq!(s.obs.observation[29], 1.0, "seed {seed}: dropped the block");
                worst = worst.max((s.obs.observation[24] - z0).abs());
            }
        }
        println!("largest height change of the held block: {worst:.5} m");
        assert!(worst <= 0.001, "the held block sagged {worst} m");
    }

    /// During oracle episodes the block stays held and does not slip in the fingers.
    #[test]
    fn the_grasp_holds_under_the_oracle() {
        let mut env = env("pick_and_lift");
        let mut oracle = Oracle::for_task("pick_and_lift").unwrap();
        let mut worst = 0.0f32;
        for seed in 0..20 {
            let start = offset(&env.reset(seed).unwrap());
            loop {
                let s = env.step(&oracle.act(&env)).unwrap();
                assert_eq!(s.obs.observation[29], 1.0, "seed {seed}: dropped the block");
                let o = offset(&s.obs);
                worst = worst.max(norm(std::array::from_fn(|i| o[i] - start[i])));
                if s.terminated || s.truncated {
                    break;
                }
            }
        }
        println!("largest slip of the block in the fingers: {worst:.4} m");
        assert!(worst < 0.005, "the block slipped {worst} m");
    }

    /// A fast motion (0.6 m/s up, across and down) does not shake the block out.
    #[test]
    fn the_block_stays_in_the_closed_gripper_during_a_fast_motion() {
        let mut env = env("pick_and_lift");
        let o = env.reset(4).unwrap();
        let start = offset(&o);
        let mut ctl = TcpController::new(env.model()).unwrap();
        let rot = ctl.panda().tcp_mat(env.data());
        let p0 = ctl.panda().tcp_pos(env.data());
        let waypoints = [
            [p0[0], p0[1], p0[2] + 0.25],
            [p0[0] - 0.1, p0[1] + 0.25, p0[2] + 0.25],
            [p0[0] + 0.05, p0[1] - 0.2, p0[2] + 0.1],
            [p0[0], p0[1], p0[2] + 0.3],
        ];
        let (mut worst, mut peak_speed) = (0.0f32, 0.0f32);
        for w in waypoints {
            for _ in 0..25 {
                let a = ctl.move_tcp(env.data(), w, rot, 0.6, -1.0).unwrap();
                let before = env.observe().observation[15..18].to_vec();
                let s = env.step(&a).unwrap();
                let v: [f32; 3] =
                    std::array::from_fn(|i| (s.obs.observation[15 + i] - before[i]) / 0.05);
                peak_speed = peak_speed.max(norm(v));
                assert_eq!(s.obs.observation[29], 1.0, "the block fell out");
                let off = offset(&s.obs);
                worst = worst.max(norm(std::array::from_fn(|i| off[i] - start[i])));
            }
        }
        println!("fast motion: peak TCP speed {peak_speed:.2} m/s, block slip {worst:.4} m");
        assert!(
            peak_speed > 0.4,
            "the motion was not fast ({peak_speed} m/s)"
        );
        assert!(worst < 0.01, "the block slipped {worst} m");
    }

    #[test]
    fn the_gripper_is_locked_closed() {
        let (mut a, mut b) = (env("pick_and_lift"), env("pick_and_lift"));
        a.reset(6).unwrap();
        b.reset(6).unwrap();
        let mut r = rng::stream(6, "locked", 0);
        for _ in 0..20 {
            let mut act: Vec<f32> = (0..8).map(|_| r.gen_range(-1.0f32..=1.0)).collect();
            let sa = a.step(&act).unwrap();
            act[7] = -act[7];
            let sb = b.step(&act).unwrap();
            assert_eq!(bits(&sa.obs), bits(&sb.obs));
        }
    }

    /// The sphere comes from its own boundary, not from around the block (RLBench): over 400
    /// seeds the sphere's x and y are uncorrelated with the block's (they were 0.71 when the
    /// sphere was placed at block xy +- 0.1 m) and often far from it.
    #[test]
    fn the_sphere_is_sampled_independently_of_the_block() {
        use panda_rl::env::tasks::pick_and_lift::{SPHERE_HIGH, SPHERE_LOW};
        let mut env = env("pick_and_lift");
        let (mut block, mut sphere) = (Vec::new(), Vec::new());
        for seed in 0..400 {
            let o = env.reset(seed).unwrap();
            let b = [f64::from(o.observation[22]), f64::from(o.observation[23])];
            let g: Vec<f64> = o.desired_goal[..3].iter().map(|&v| f64::from(v)).collect();
            for i in 0..3 {
                assert!(
                    (SPHERE_LOW[i] as f32..SPHERE_HIGH[i] as f32).contains(&o.desired_goal[i]),
                    "seed {seed}: {g:?}"
                );
            }
            block.push(b);
            sphere.push([g[0], g[1]]);
        }
        for axis in 0..2 {
            let xs: Vec<f64> = block.iter().map(|b| b[axis]).collect();
            let ys: Vec<f64> = sphere.iter().map(|s| s[axis]).collect();
            let r = correlation(&xs, &ys);
            assert!(r.abs() < 0.2, "axis {axis}: correlation {r}");
        }
        let far = block
            .iter()
            .zip(&sphere)
            .filter(|(b, s)| (b[0] - s[0]).hypot(b[1] - s[1]) > 0.15)
            .count();
        assert!(
            far > 100,
            "only {far} of 400 spheres more than 0.15 m from the block"
        );
    }

    fn correlation(x: &[f64], y: &[f64]) -> f64 {
        let n = x.len() as f64;
        let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
        let cov: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let vx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
        let vy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
        cov / (vx * vy).sqrt()
    }

    #[test]
    fn goal_is_the_sphere_with_the_held_flag() {
        let mut env = env("pick_and_lift");
        let o = env.reset(2).unwrap();
        let sphere = env
            .model()
            .id(panda_rl::mujoco::ObjType::Body, "success")
            .unwrap();
        let centre = env.data().body_pos(sphere).map(|v| v as f32);
        assert_eq!(&o.desired_goal[..3], &centre[..]);
        assert_eq!(o.desired_goal[3], 1.0);
        assert_eq!(env.info().eps, 0.04);
        let sphere_height = o.desired_goal[2];
        assert!((0.15..0.3).contains(&sphere_height));
    }
}
