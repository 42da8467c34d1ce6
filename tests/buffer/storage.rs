//! Storage: checkpoint round trips that continue exactly, rejected pushes, config validation,
//! determinism and memory accounting.

use crate::buffer_support;

use buffer_support::{buffer, push_step, state, Log, DIMS, GOAL_SPACE};
use panda_rl::buffer::Transition;
use panda_rl::buffer::{
    BufferConfig, BufferError, Dims, HerConfig, HerStrategy, PerConfig, ReplayBuffer,
};
use panda_rl::rng;
use panda_rl::store::checkpoint::Checkpoint;
use rand::Rng as _;

fn per_her(capacity: usize) -> BufferConfig {
    BufferConfig {
        capacity,
        per: Some(PerConfig::default()),
        her: HerConfig {
            strategy: HerStrategy::FinalFuture,
            k: 4,
            ..HerConfig::default()
        },
    }
}

/// Samples, updates priorities and pushes more episodes (overwriting old ones); returns every
/// batch.
fn continue_run(buf: &mut ReplayBuffer, log: &mut Log, seed: u64) -> Vec<panda_rl::buffer::Batch> {
    let mut r = rng::stream(seed, "continue", 0);
    let mut out = Vec::new();
    for round in 0..20 {
        let b = buf.sample(64).unwrap();
        if buf.config().per.is_some() {
            let td: Vec<f32> = (0..b.size).map(|_| r.gen_range(-2.0..2.0)).collect();
            buf.update_priorities(&b.indices, &td).unwrap();
        }
        out.push(b);
        buf.set_progress(round * 100);
        let len = r.gen_range(1..=15);
        log.push_episode(buf, len, r.gen_bool(0.5));
    }
    out
}

fn prepared(cfg: BufferConfig, seed: u64) -> (ReplayBuffer, Log) {
    let mut buf = buffer(cfg, seed);
    let mut log = Log::default();
    let mut r = rng::stream(seed, "prepare", 0);
    for _ in 0..30 {
        let len = r.gen_range(1..=15);
        log.push_episode(&mut buf, len, r.gen_bool(0.5));
        let b = buf.sample(32).unwrap();
        if buf.config().per.is_some() {
            let td: Vec<f32> = (0..b.size).map(|_| r.gen_range(0.0..5.0)).collect();
            buf.update_priorities(&b.indices, &td).unwrap();
        }
    }
    (buf, log)
}

#[test]
fn save_restore_sample_gives_the_same_batches() {
    let configs = [
        per_her(120),
        BufferConfig {
            capacity: 120,
            ..BufferConfig::default()
        },
        BufferConfig {
            capacity: 500,
            her: HerConfig {
                strategy: HerStrategy::Future,
                k: 4,
                ..HerConfig::default()
            },
            ..BufferConfig::default()
        },
    ];
    for cfg in configs {
        let (mut buf, mut log) = prepared(cfg.clone(), 51);
        let mut ck = Checkpoint::new();
        buf.save(&mut ck, "buffer");
        let bytes = ck.to_bytes();
        let ck = Checkpoint::from_bytes(&bytes, "test").unwrap();
        let mut restored = ReplayBuffer::restore(&ck, "buffer").unwrap();
        assert!(
            restored == buf,
            "restored buffer differs: {restored:?} vs {buf:?}"
        );
        // load() into a fresh buffer of the same config does the same.
        let mut loaded = buffer(cfg, 999);
        loaded.load(&ck, "buffer").unwrap();
        assert!(loaded == buf);

        let log0 = log.clone();
        let a = continue_run(&mut buf, &mut log, 7);
        let b = continue_run(&mut restored, &mut log0.clone(), 7);
        let c = continue_run(&mut loaded, &mut log0.clone(), 7);
        assert_eq!(a, b);
        assert_eq!(a, c);
        assert!(restored == buf);
    }
}

#[test]
fn save_mid_episode_continues_exactly() {
    let (mut buf, log) = prepared(per_her(200), 52);
    let e = log.len.len() as u64;
    for s in 0..5 {
        push_step(&mut buf, e, s, 9, true);
    }
    let mut ck = Checkpoint::new();
    buf.save(&mut ck, "replay");
    let mut restored = ReplayBuffer::restore(&ck, "replay").unwrap();
    assert!(restored == buf);
    assert_eq!(restored.open_steps(), 5);
    for b in [&mut buf, &mut restored] {
        for s in 5..9 {
            push_step(b, e, s, 9, true);
        }
        b.end_episode();
    }
    assert_eq!(buf.sample(128).unwrap(), restored.sample(128).unwrap());
    // The restored open episode still checks continuity.
    let mut restored = ReplayBuffer::restore(&ck, "replay").unwrap();
    let g = buffer_support::desired(e, 9, true);
    let wrong = state(e, 7, g);
    let next = state(e, 8, g);
    let err = restored
        .push(&Transition {
            obs: &wrong,
            action: &[0.0, 0.0],
            reward: 0.0,
            next_obs: &next,
            terminated: false,
            truncated: false,
        })
        .unwrap_err();
    assert!(err.to_string().contains("is not the next_obs"), "{err}");
}

#[test]
fn checkpoint_mismatch_and_corruption_are_errors() {
    let (buf, _) = prepared(per_her(120), 53);
    let mut ck = Checkpoint::new();
    buf.save(&mut ck, "buffer");
    let mut other = buffer(per_her(121), 1);
    let err = other.load(&ck, "buffer").unwrap_err().to_string();
    assert!(err.contains("config") && err.contains("121"), "{err}");
    let err = ReplayBuffer::restore(&ck, "nope").unwrap_err().to_string();
    assert!(err.contains("no section 'nope'"), "{err}");
    let full = ck.get("buffer").unwrap().to_vec();
    for cut in [0, 10, full.len() / 2, full.len() - 1] {
        let mut bad = Checkpoint::new();
        bad.put("buffer", full[..cut].to_vec());
        let err = ReplayBuffer::restore(&bad, "buffer")
            .unwrap_err()
            .to_string();
        assert!(err.contains("section 'buffer'"), "{err}");
    }
    let mut extra = full.clone();
    extra.push(0);
    let mut bad = Checkpoint::new();
    bad.put("buffer", extra);
    let err = ReplayBuffer::restore(&bad, "buffer")
        .unwrap_err()
        .to_string();
    assert!(err.contains("trailing"), "{err}");
}

fn try_push(buf: &mut ReplayBuffer, t: &Transition) -> String {
    let before = buf.clone();
    let err = buf.push(t).unwrap_err();
    assert!(*buf == before, "a rejected push changed the buffer");
    assert!(matches!(err, BufferError::Push(_)));
    err.to_string()
}

#[test]
fn bad_pushes_are_rejected_without_changes() {
    let mut buf = buffer(
        BufferConfig {
            capacity: 10,
            ..BufferConfig::default()
        },
        54,
    );
    let g = [3.0, 3.0];
    let s0 = state(0, 0, g);
    let s1 = state(0, 1, g);
    let ok = Transition {
        obs: &s0,
        action: &[0.0, 0.0],
        reward: 0.0,
        next_obs: &s1,
        terminated: false,
        truncated: false,
    };
    let err = try_push(
        &mut buf,
        &Transition {
            action: &[0.0],
            ..ok
        },
    );
    assert!(
        err.contains("action has 1 values, the buffer expects 2"),
        "{err}"
    );
    let mut nan = s1.clone();
    nan.observation[1] = f32::NAN;
    let err = try_push(
        &mut buf,
        &Transition {
            next_obs: &nan,
            ..ok
        },
    );
    assert!(err.contains("next_obs.observation[1] is NaN"), "{err}");
    let err = try_push(&mut buf, &Transition { reward: 1.0, ..ok });
    assert!(
        err.contains("reward 1 differs from compute_reward"),
        "{err}"
    );
    let mut moved = s1.clone();
    moved.desired_goal[0] = 4.0;
    let err = try_push(
        &mut buf,
        &Transition {
            next_obs: &moved,
            ..ok
        },
    );
    assert!(
        err.contains("desired goal changed within a transition"),
        "{err}"
    );
    let err = try_push(
        &mut buf,
        &Transition {
            terminated: true,
            truncated: true,
            ..ok
        },
    );
    assert!(err.contains("both terminated and truncated"), "{err}");

    buf.push(&ok).unwrap();
    // The next step must start where this one ended, with the same goal.
    let s2 = state(0, 2, g);
    let err = try_push(
        &mut buf,
        &Transition {
            obs: &s0,
            next_obs: &s2,
            ..ok
        },
    );
    assert!(
        err.contains("obs of step 1 is not the next_obs of step 0"),
        "{err}"
    );
    let other_goal = [5.0, 5.0];
    let (t1, t2) = (state(0, 1, other_goal), state(0, 2, other_goal));
    let err = try_push(
        &mut buf,
        &Transition {
            obs: &t1,
            next_obs: &t2,
            ..ok
        },
    );
    assert!(err.contains("desired goal changed at step 1"), "{err}");
    // After a truncated step only end_episode is accepted.
    buf.push(&Transition {
        obs: &s1,
        next_obs: &s2,
        truncated: true,
        ..ok
    })
    .unwrap();
    let s3 = state(0, 3, g);
    let err = try_push(
        &mut buf,
        &Transition {
            obs: &s2,
            next_obs: &s3,
            ..ok
        },
    );
    assert!(err.contains("call end_episode first"), "{err}");
    buf.end_episode();
    assert_eq!(buf.len(), 2);
    buf.end_episode(); // nothing open: no effect
    assert_eq!((buf.len(), buf.episodes()), (2, 1));

    // An episode must fit in the ring: 10 rows hold at most 9 steps.
    for s in 0..9 {
        push_step(&mut buf, 1, s, 100, false);
    }
    let g1 = buffer_support::desired(1, 100, false);
    let (a, b) = (state(1, 9, g1), state(1, 10, g1));
    let err = try_push(
        &mut buf,
        &Transition {
            obs: &a,
            action: &[1.0, 9.0],
            next_obs: &b,
            ..ok
        },
    );
    assert!(
        err.contains("episode of 10 steps does not fit in capacity 10"),
        "{err}"
    );
}

#[test]
fn config_defaults_parse_and_validation() {
    let cfg: BufferConfig = serde_yaml::from_str("{}").unwrap();
    assert_eq!(cfg, BufferConfig::default());
    assert_eq!(cfg.capacity, 500_000);
    assert!(cfg.per.is_none());
    assert_eq!(cfg.her.strategy, HerStrategy::None);
    let cfg: BufferConfig = serde_yaml::from_str("per: {}\nher: {strategy: future}").unwrap();
    let per = cfg.per.as_ref().unwrap();
    assert_eq!(
        (per.alpha, per.beta0, per.apply_is_weights),
        (0.6, 0.4, true)
    );
    assert_eq!(cfg.her.k, 4);
    assert_eq!(cfg.her.relabel_fraction(), 0.8);
    cfg.validate().unwrap();

    let err = serde_yaml::from_str::<BufferConfig>("per: {alpah: 0.5}")
        .unwrap_err()
        .to_string();
    assert!(err.contains("unknown field `alpah`"), "{err}");
    let err = serde_yaml::from_str::<BufferConfig>("her: {strategy: futur}")
        .unwrap_err()
        .to_string();
    assert!(err.contains("unknown variant `futur`"), "{err}");

    let invalid = [
        ("capacity: 1", "buffer.capacity: must be at least 2"),
        (
            "per: {alpha: 1.5}",
            "buffer.per.alpha: must be in [0, 1], got 1.5",
        ),
        (
            "per: {beta0: -0.1}",
            "buffer.per.beta0: must be in [0, 1], got -0.1",
        ),
        (
            "per: {eps: 0}",
            "buffer.per.eps: must be finite and at least 1e-10",
        ),
        (
            "per: {beta_horizon: 0}",
            "buffer.per.beta_horizon: must be at least 1",
        ),
        (
            "per: {beta_steps: 0}",
            "buffer.per.beta_steps: must be at least 1",
        ),
        ("her: {k: 0}", "buffer.her.k: must be at least 1"),
    ];
    for (yaml, msg) in invalid {
        let cfg: BufferConfig = serde_yaml::from_str(yaml).unwrap();
        let err = cfg.validate().unwrap_err().to_string();
        assert!(err.contains(msg), "{yaml}: {err}");
        let err = ReplayBuffer::new(cfg, DIMS, GOAL_SPACE, rng::stream(0, "b", 0)).unwrap_err();
        assert!(err.to_string().contains(msg));
    }
    let err = ReplayBuffer::new(
        BufferConfig::default(),
        Dims { goal: 3, ..DIMS },
        GOAL_SPACE,
        rng::stream(0, "b", 0),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("goal size 3 does not match the goal space's dimension 2"),
        "{err}"
    );
}

#[test]
fn bad_sample_and_priority_calls_are_errors() {
    let mut buf = buffer(per_her(100), 55);
    let err = buf.sample(8).unwrap_err().to_string();
    assert!(err.contains("no completed episode"), "{err}");
    let mut log = Log::default();
    log.push_episode(&mut buf, 5, false);
    assert!(buf
        .sample(0)
        .unwrap_err()
        .to_string()
        .contains("at least 1"));
    assert!(buf
        .sample_with_beta(4, 1.5)
        .unwrap_err()
        .to_string()
        .contains("beta must be in [0, 1], got 1.5"));
    let before = buf.clone();
    let err = buf.update_priorities(&[0, 1], &[1.0]).unwrap_err();
    assert!(
        err.to_string().contains("2 indices but 1 td errors"),
        "{err}"
    );
    let err = buf.update_priorities(&[0, 100], &[1.0, 1.0]).unwrap_err();
    assert!(
        err.to_string().contains("indices[1] = 100 is outside"),
        "{err}"
    );
    let err = buf
        .update_priorities(&[0, 1], &[1.0, f32::INFINITY])
        .unwrap_err();
    assert!(err.to_string().contains("td_errors[1] is inf"), "{err}");
    assert!(buf == before);
    // Slot 5 is the episode's last state and slot 6 was never written: skipped.
    assert_eq!(
        buf.update_priorities(&[0, 5, 6], &[1.0, 1.0, 1.0]).unwrap(),
        1
    );

    let mut uniform = buffer(BufferConfig::default(), 56);
    Log::default().push_episode(&mut uniform, 3, true);
    let err = uniform.update_priorities(&[0], &[1.0]).unwrap_err();
    assert!(err.to_string().contains("samples uniformly"), "{err}");
    assert_eq!(uniform.beta(), None);
}

#[test]
fn same_seed_same_batches_other_seed_other_batches() {
    let (mut a, _) = prepared(per_her(300), 57);
    let (mut b, _) = prepared(per_her(300), 57);
    let (mut c, _) = prepared(per_her(300), 58);
    let (x, y, z) = (
        a.sample(256).unwrap(),
        b.sample(256).unwrap(),
        c.sample(256).unwrap(),
    );
    assert_eq!(x, y);
    assert_ne!(x.indices, z.indices);
}

#[test]
fn memory_per_transition_of_a_full_buffer() {
    // 10 episodes of 200 steps fill 2010 rows exactly.
    for cfg in [
        BufferConfig {
            capacity: 2010,
            ..BufferConfig::default()
        },
        BufferConfig {
            capacity: 2010,
            per: Some(PerConfig::default()),
            ..BufferConfig::default()
        },
    ] {
        let mut buf = buffer(cfg.clone(), 59);
        let mut log = Log::default();
        for _ in 0..10 {
            log.push_episode(&mut buf, 200, false);
        }
        assert_eq!(buf.len(), 2000);
        let row = 4 * (3 + 2 + 2);
        let rows = (row * 2010) as f64;
        let trees = if cfg.per.is_some() {
            2.0 * 2.0 * 2048.0 * 8.0
        } else {
            0.0
        };
        // Everything but the episode table, which is a few dozen bytes per episode.
        let floor = (rows + trees) / 2000.0;
        let measured = buf.bytes_per_transition();
        let layout = ReplayBuffer::layout_bytes_per_transition(&cfg, DIMS, 200);
        assert!(
            floor < layout && layout < floor + 1.0,
            "{layout} vs {floor}"
        );
        assert!(
            floor < measured && measured < floor + 2.0,
            "{measured} vs {floor}"
        );
    }
}
