//! Sampling: uniform and PER frequencies (chi-square), IS weights, beta schedules, HER goals,
//! rewards and relabel fractions, and the ring never serving an overwritten episode.

use crate::buffer_support;

use buffer_support::{buffer, desired, rows, Log, Row, GOAL_SPACE};
use panda_rl::buffer::{BetaSchedule, BufferConfig, HerConfig, HerStrategy, PerConfig};
use panda_rl::rng;
use rand::Rng as _;

/// Chi-square critical value for 15 degrees of freedom at significance 0.001.
const CHI2_15_P001: f64 = 37.697;

fn chi_square(counts: &[u64], probs: &[f64]) -> f64 {
    let n: u64 = counts.iter().sum();
    counts
        .iter()
        .zip(probs)
        .map(|(&c, &p)| {
            let e = p * n as f64;
            (c as f64 - e).powi(2) / e
        })
        .sum()
}

fn per(alpha: f64) -> BufferConfig {
    BufferConfig {
        capacity: 64,
        per: Some(PerConfig {
            alpha,
            ..PerConfig::default()
        }),
        ..BufferConfig::default()
    }
}

fn her(strategy: HerStrategy, k: u32) -> HerConfig {
    HerConfig {
        strategy,
        k,
        ..HerConfig::default()
    }
}

#[test]
fn uniform_frequencies_pass_chi_square() {
    let mut buf = buffer(
        BufferConfig {
            capacity: 64,
            ..BufferConfig::default()
        },
        11,
    );
    let mut log = Log::default();
    for (len, success) in [(5, true), (7, false), (4, false)] {
        log.push_episode(&mut buf, len, success);
    }
    assert_eq!(buf.len(), 16);
    let offset = [0usize, 5, 12];
    let mut counts = vec![0u64; 16];
    for _ in 0..1000 {
        for r in rows(&buf.sample(64).unwrap()) {
            counts[offset[r.episode as usize] + r.step as usize] += 1;
            assert_eq!(r.weight, 1.0);
        }
    }
    let chi = chi_square(&counts, &[1.0 / 16.0; 16]);
    eprintln!("uniform: chi-square {chi:.2} (15 dof, critical {CHI2_15_P001} at 0.001)");
    assert!(chi < CHI2_15_P001, "chi-square {chi}");
}

#[test]
fn per_frequencies_follow_p_alpha() {
    let alpha = 0.6;
    let mut buf = buffer(per(alpha), 12);
    let mut log = Log::default();
    log.push_episode(&mut buf, 16, false);
    let slots: Vec<usize> = (0..16).collect();
    let tds: Vec<f32> = (0..16).map(|i| 0.1 * ((i + 1) as f32).powf(1.5)).collect();
    assert_eq!(buf.update_priorities(&slots, &tds).unwrap(), 16);
    let eps = PerConfig::default().eps;
    let probs = |a: f64| -> Vec<f64> {
        let w: Vec<f64> = tds
            .iter()
            .map(|&t| (f64::from(t).abs() + eps).powf(a))
            .collect();
        let s: f64 = w.iter().sum();
        w.iter().map(|x| x / s).collect()
    };
    let mut counts = vec![0u64; 16];
    for _ in 0..2000 {
        for r in rows(&buf.sample(64).unwrap()) {
            assert_eq!(r.index, r.step as usize);
            counts[r.index] += 1;
        }
    }
    let chi = chi_square(&counts, &probs(alpha));
    eprintln!(
        "PER: chi-square {chi:.2} vs p^alpha, {:.0} vs p^1, {:.0} vs uniform (critical {CHI2_15_P001})",
        chi_square(&counts, &probs(1.0)),
        chi_square(&counts, &probs(0.0))
    );
    assert!(chi < CHI2_15_P001, "chi-square {chi} against p^alpha");
    // The test can fail: the same counts are far from p^1 and from uniform.
    assert!(chi_square(&counts, &probs(1.0)) > 10.0 * CHI2_15_P001);
    assert!(chi_square(&counts, &probs(0.0)) > 10.0 * CHI2_15_P001);
}

/// Priorities k^2 with alpha 0.5 make every leaf and sum exact, so the weights must equal the
/// formula w_i = (N P(i))^-beta / max_j (N P(j))^-beta bit for bit.
#[test]
fn is_weights_equal_the_formula_exactly() {
    for apply in [true, false] {
        let mut cfg = per(0.5);
        let pc = cfg.per.as_mut().unwrap();
        pc.eps = 0.25;
        pc.apply_is_weights = apply;
        pc.beta_horizon = 100;
        let mut buf = buffer(cfg, 13);
        let mut log = Log::default();
        log.push_episode(&mut buf, 8, false);
        log.push_episode(&mut buf, 3, true);
        assert_eq!(buf.len(), 11);
        // Episode 0 lives in slots 0..8, episode 1 in slots 9..12.
        let slots: Vec<usize> = (0..8).collect();
        let tds: Vec<f32> = (1..=8).map(|k| (k * k) as f32 - 0.25).collect();
        buf.update_priorities(&slots, &tds).unwrap();
        // Episode 1 kept the initial priority 1; the largest seen is now 64.
        assert_eq!(buf.max_priority(), Some(64.0));
        let leaf = |s: usize| -> f64 {
            if s < 8 {
                (s + 1) as f64
            } else {
                1.0
            }
        };
        for s in 0..13 {
            let expected = match s {
                0..=7 | 9..=11 => leaf(s),
                _ => 0.0,
            };
            assert_eq!(buf.priority_leaf(s), Some(expected), "slot {s}");
        }
        let total: f64 = 36.0 + 3.0;
        assert_eq!(buf.priority_total_and_min(), Some((total, 1.0)));
        let n = 11.0;
        for (progress, nominal) in [(0, 0.4), (50, 0.7), (100, 1.0)] {
            buf.set_progress(progress);
            let beta = buf.beta().unwrap();
            assert!(
                (beta - nominal).abs() < 1e-15,
                "beta {beta} at progress {progress}"
            );
            for r in rows(&buf.sample(32).unwrap()) {
                let p = leaf(r.index) / total;
                let expected = if apply {
                    ((n * p).powf(-beta) / (n * (1.0 / total)).powf(-beta)) as f32
                } else {
                    1.0
                };
                assert_eq!(r.weight.to_bits(), expected.to_bits(), "slot {}", r.index);
                assert!(r.weight <= 1.0);
            }
        }
        // An explicit beta overrides the schedule.
        for r in rows(&buf.sample_with_beta(16, 0.25).unwrap()) {
            let p = leaf(r.index) / total;
            let expected = if apply {
                ((n * p).powf(-0.25) / (n * (1.0 / total)).powf(-0.25)) as f32
            } else {
                1.0
            };
            assert_eq!(r.weight.to_bits(), expected.to_bits());
        }
        // New transitions enter at the largest priority seen: 64^0.5 = 8.
        log.push_episode(&mut buf, 2, false);
        assert_eq!(buf.priority_leaf(13), Some(8.0));
        assert_eq!(buf.priority_leaf(14), Some(8.0));
        assert_eq!(
            buf.priority_leaf(15),
            Some(0.0),
            "an episode's last row is no transition"
        );
    }
}

#[test]
fn beta_schedules() {
    let pc = |schedule| PerConfig {
        beta0: 0.4,
        beta_schedule: schedule,
        beta_horizon: 3000,
        beta_steps: 10,
        ..PerConfig::default()
    };
    let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-15, "beta {a}, expected {b}");
    let linear = pc(BetaSchedule::Linear);
    close(linear.beta(0), 0.4);
    close(linear.beta(1500), 0.7);
    close(linear.beta(3000), 1.0);
    close(linear.beta(9000), 1.0);
    // The seed paper's variant: +0.06 after each tenth of the horizon.
    let stepped = pc(BetaSchedule::Stepped);
    for (progress, k) in [(0, 0), (299, 0), (300, 1), (1650, 5), (2999, 9), (3000, 10)] {
        close(stepped.beta(progress), 0.4 + 0.06 * f64::from(k));
    }
    close(stepped.beta(u64::MAX), 1.0);
    // The authors' buffer: numpy's linspace(0.4, 1.0, 10)[k] for the k-th tenth of training,
    // 1.0 from 90% on; values written out, not computed by the same formula.
    let linspace = [
        0.4,
        0.466_666_666_666_666_7,
        0.533_333_333_333_333_3,
        0.6,
        0.666_666_666_666_666_7,
        0.733_333_333_333_333_3,
        0.8,
        0.866_666_666_666_666_7,
        0.933_333_333_333_333_3,
        1.0,
    ];
    let authors = pc(BetaSchedule::AuthorsLinspace);
    for (progress, k) in [
        (0, 0),
        (299, 0),
        (300, 1),
        (1650, 5),
        (2699, 8),
        (2700, 9),
        (2999, 9),
        (3000, 9),
    ] {
        close(authors.beta(progress), linspace[k]);
    }
    close(authors.beta(u64::MAX), 1.0);
    let one = PerConfig {
        beta_steps: 1,
        ..authors.clone()
    };
    assert_eq!(one.beta(2999), 0.4);
    let yaml: PerConfig = serde_yaml::from_str("beta_schedule: authors_linspace").unwrap();
    assert_eq!(yaml.beta_schedule, BetaSchedule::AuthorsLinspace);
    assert_eq!(pc(BetaSchedule::Constant).beta(5000), 0.4);
}

/// Episodes of lengths 1..=30, a third of them successful, in a buffer that holds them all.
fn filled(cfg: BufferConfig, seed: u64) -> (panda_rl::buffer::ReplayBuffer, Log) {
    let mut buf = buffer(cfg, seed);
    let mut log = Log::default();
    let mut r = rng::stream(seed, "episodes", 0);
    for _ in 0..40 {
        let len = r.gen_range(1..=30);
        log.push_episode(&mut buf, len, r.gen_bool(1.0 / 3.0));
    }
    (buf, log)
}

/// Checks one decoded row: its goal source per strategy, reward and done.
fn check_row(r: &Row, log: &Log, strategy: HerStrategy) {
    let e = r.episode as usize;
    let len = log.len[e];
    assert!(r.step < len);
    let next_achieved = [r.episode as f32, (r.step + 1) as f32];
    assert_eq!(r.reward, GOAL_SPACE.compute_reward(&next_achieved, &r.goal));
    if !r.relabelled {
        assert_eq!(r.goal, desired(r.episode, len, log.success[e]));
        let done = log.success[e] && r.step + 1 == len;
        assert_eq!(r.done, if done { 1.0 } else { 0.0 });
        return;
    }
    assert_eq!(
        r.done, r.reward,
        "a relabelled transition is done iff its reward is 1"
    );
    assert_eq!(r.goal[0], r.episode as f32, "goal from the same episode");
    // goal[1] is the state index j + 1 of the transition j whose next achieved goal it is.
    let j1 = r.goal[1] as u64;
    match strategy {
        HerStrategy::Final => assert_eq!(j1, len),
        HerStrategy::Future | HerStrategy::FinalFuture => {
            assert!(
                r.step < j1 && j1 <= len,
                "future goal {j1} for step {}",
                r.step
            )
        }
        HerStrategy::Episode => assert!(1 <= j1 && j1 <= len),
        HerStrategy::None => panic!("relabelled without HER"),
    }
}

fn her_run(strategy: HerStrategy, with_per: bool, expected_fraction: f64) {
    let cfg = BufferConfig {
        capacity: 2000,
        per: with_per.then(PerConfig::default),
        her: her(strategy, 4),
    };
    let (mut buf, log) = filled(cfg, 21);
    let mut r = rng::stream(21, "td", 0);
    let (mut n, mut relabelled, mut relabelled_hits) = (0u64, 0u64, 0u64);
    for _ in 0..800 {
        let b = buf.sample(256).unwrap();
        for row in rows(&b) {
            check_row(&row, &log, strategy);
            n += 1;
            relabelled += u64::from(row.relabelled);
            relabelled_hits += u64::from(row.relabelled && row.reward == 1.0);
        }
        if with_per {
            let td: Vec<f32> = (0..b.size).map(|_| r.gen_range(0.0..2.0)).collect();
            buf.update_priorities(&b.indices, &td).unwrap();
        }
    }
    let f = relabelled as f64 / n as f64;
    eprintln!(
        "{strategy:?} (PER {with_per}): relabelled {f:.4} of {n}, expected {expected_fraction:.4}"
    );
    // 204,800 draws: the binomial standard deviation is below 0.0009, the bound is 0.005.
    assert!(
        (f - expected_fraction).abs() < 0.005,
        "{strategy:?}: relabelled fraction {f}, expected {expected_fraction}"
    );
    assert!(relabelled_hits > 0 && relabelled_hits < relabelled);
}

#[test]
fn her_future_goals_come_from_the_same_episode_at_or_after_t() {
    her_run(HerStrategy::Future, false, 0.8);
    her_run(HerStrategy::Future, true, 0.8);
}

#[test]
fn her_final_goal_is_the_last_achieved_goal() {
    her_run(HerStrategy::Final, false, 0.8);
    her_run(HerStrategy::Final, true, 0.8);
}

#[test]
fn her_episode_goals_come_from_the_same_episode() {
    her_run(HerStrategy::Episode, false, 0.8);
    her_run(HerStrategy::Episode, true, 0.8);
}

#[test]
fn her_final_plus_future_relabels_five_sixths() {
    her_run(HerStrategy::FinalFuture, false, 5.0 / 6.0);
    her_run(HerStrategy::FinalFuture, true, 5.0 / 6.0);
    let mix = her(HerStrategy::FinalFuture, 4).mix();
    assert_eq!(
        (mix.real, mix.final_goal, mix.future),
        (1.0 / 6.0, 1.0 / 6.0, 4.0 / 6.0)
    );
}

/// The `final_future` split itself: a sampled transition at step t of an episode of L steps
/// keeps its real goal with probability 1/(k+2), gets the final goal with 1/(k+2) and a
/// future goal ag'_j, j uniform in [t, L-1], with k/(k+2) (k = 4: 1/6, 1/6, 4/6). A future
/// draw can land on the final goal too, so the observed categories (real, final, earlier
/// future goal) have per-row probabilities 1/(k+2), 1/(k+2) + k/(k+2)/(L-t) and
/// k/(k+2) (L-t-1)/(L-t); the counts must pass a chi-square test against their sums.
#[test]
fn her_final_future_splits_final_and_future_goals_as_one_to_k() {
    // Chi-square critical value for 2 degrees of freedom at significance 0.001.
    const CHI2_2_P001: f64 = 13.816;
    for (k, with_per) in [(4u32, false), (4, true), (2, false)] {
        let cfg = BufferConfig {
            capacity: 2000,
            per: with_per.then(PerConfig::default),
            her: her(HerStrategy::FinalFuture, k),
        };
        let (mut buf, log) = filled(cfg, 23);
        let share = 1.0 / (f64::from(k) + 2.0);
        let future = f64::from(k) * share;
        let mut counts = [0u64; 3];
        let mut expected = [0f64; 3];
        for _ in 0..300 {
            for row in rows(&buf.sample(256).unwrap()) {
                let len = log.len[row.episode as usize];
                let left = (len - row.step) as f64;
                expected[0] += share;
                expected[1] += share + future / left;
                expected[2] += future * (left - 1.0) / left;
                let category = if !row.relabelled {
                    0
                } else if row.goal[1] as u64 == len {
                    1
                } else {
                    2
                };
                counts[category] += 1;
            }
        }
        let chi2: f64 = (0..3)
            .map(|c| (counts[c] as f64 - expected[c]).powi(2) / expected[c])
            .sum();
        eprintln!(
            "k {k} (PER {with_per}): counts {counts:?}, expected {expected:.0?}, chi2 {chi2:.2}"
        );
        assert!(
            chi2 < CHI2_2_P001,
            "k {k} (PER {with_per}): counts {counts:?} against {expected:?}: chi-square {chi2}"
        );
    }
}

#[test]
fn no_her_never_relabels() {
    let (mut buf, log) = filled(BufferConfig::default(), 22);
    for row in rows(&buf.sample(4096).unwrap()) {
        assert!(!row.relabelled);
        check_row(&row, &log, HerStrategy::None);
    }
}

/// A 50-row ring, episodes of 1..=12 steps: the sampled episodes are exactly the intact ones.
#[test]
fn overwritten_episodes_are_never_sampled() {
    let configs = [
        BufferConfig {
            capacity: 50,
            ..BufferConfig::default()
        },
        BufferConfig {
            capacity: 50,
            per: Some(PerConfig::default()),
            her: her(HerStrategy::Future, 4),
        },
        BufferConfig {
            capacity: 50,
            her: her(HerStrategy::Episode, 2),
            ..BufferConfig::default()
        },
    ];
    for cfg in configs {
        let strategy = cfg.her.strategy;
        let cap = cfg.capacity;
        let with_per = cfg.per.is_some();
        let mut buf = buffer(cfg, 31);
        let mut log = Log::default();
        let mut r = rng::stream(31, "ring", 0);
        for _ in 0..80 {
            let len = r.gen_range(1..=12);
            log.push_episode(&mut buf, len, r.gen_bool(0.3));
            assert_eq!(buf.len() as u64, log.intact_transitions(cap));
            let b = buf.sample(128).unwrap();
            for row in rows(&b) {
                assert!(
                    log.intact(row.episode, cap),
                    "episode {} was overwritten",
                    row.episode
                );
                check_row(&row, &log, strategy);
            }
            if with_per {
                let td: Vec<f32> = (0..b.size).map(|_| r.gen_range(0.0..3.0)).collect();
                buf.update_priorities(&b.indices, &td).unwrap();
            }
        }
        // Every intact episode is served.
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..50 {
            seen.extend(rows(&buf.sample(256).unwrap()).iter().map(|r| r.episode));
        }
        let intact: std::collections::BTreeSet<u64> = (0..log.len.len() as u64)
            .filter(|&e| log.intact(e, cap))
            .collect();
        assert_eq!(seen, intact);
        assert_eq!(buf.episodes(), intact.len());
    }
}

/// An open episode is never sampled, whatever the ring has overwritten.
/// Without HER and PER the episode being collected is sampled too (stable-baselines3's plain
/// replay buffer): every transition pushed so far, finished or not, uniformly, with its real
/// goal, reward and done flag; with HER or PER only completed episodes are.
#[test]
fn plain_buffer_samples_the_open_episode_uniformly() {
    let mut buf = buffer(
        BufferConfig {
            capacity: 200,
            ..BufferConfig::default()
        },
        42,
    );
    assert!(buf.samples_open_episode());
    assert!(buf.sample(1).is_err(), "nothing pushed yet");
    let mut log = Log::default();
    log.push_episode(&mut buf, 6, true);
    // Episode 1 (10 steps, to end successfully) is open after 4 of them.
    for s in 0..4 {
        buffer_support::push_step(&mut buf, 1, s, 10, true);
    }
    assert_eq!(buf.len(), 10);
    let mut counts = [0u64; 10];
    for _ in 0..200 {
        for r in rows(&buf.sample(64).unwrap()) {
            assert!(!r.relabelled);
            let (len, success) = if r.episode == 0 {
                (6, true)
            } else {
                (10, true)
            };
            assert_eq!(r.goal, desired(r.episode, len, success));
            let next_achieved = [r.episode as f32, (r.step + 1) as f32];
            assert_eq!(r.reward, GOAL_SPACE.compute_reward(&next_achieved, &r.goal));
            assert_eq!(
                r.done,
                if r.episode == 0 && r.step == 5 {
                    1.0
                } else {
                    0.0
                }
            );
            counts[if r.episode == 0 { r.step } else { 6 + r.step } as usize] += 1;
        }
    }
    let chi2 = chi_square(&counts, &[0.1; 10]);
    // Chi-square critical value for 9 degrees of freedom at significance 0.001.
    assert!(
        chi2 < 27.877,
        "not uniform over the 10 transitions: {counts:?}, chi2 {chi2}"
    );
    // An open episode alone is sampleable too.
    let mut fresh = buffer(BufferConfig::default(), 43);
    buffer_support::push_step(&mut fresh, 0, 0, 5, false);
    assert_eq!(fresh.len(), 1);
    assert_eq!(rows(&fresh.sample(3).unwrap())[0].step, 0);
    // HER or PER: completed episodes only.
    for cfg in [
        BufferConfig {
            her: her(HerStrategy::Future, 4),
            ..BufferConfig::default()
        },
        BufferConfig {
            per: Some(PerConfig::default()),
            ..BufferConfig::default()
        },
    ] {
        let mut b = buffer(cfg, 44);
        assert!(!b.samples_open_episode());
        buffer_support::push_step(&mut b, 0, 0, 5, false);
        assert_eq!(b.len(), 0);
        assert!(b.sample(1).is_err());
    }
}

#[test]
fn open_episode_is_not_sampled() {
    let mut buf = buffer(
        BufferConfig {
            capacity: 30,
            per: Some(PerConfig::default()),
            her: her(HerStrategy::Future, 4),
        },
        41,
    );
    let mut log = Log::default();
    log.push_episode(&mut buf, 10, false);
    for s in 0..15 {
        buffer_support::push_step(&mut buf, 1, s, 20, false);
        // The open episode writes rows 11..; episode 0 (rows 0..=10) is dropped at row 30.
        let expected = if 11 + s + 2 <= 30 { 10 } else { 0 };
        assert_eq!(buf.len(), expected);
        if expected > 0 {
            assert!(rows(&buf.sample(64).unwrap())
                .iter()
                .all(|r| r.episode == 0));
        } else {
            assert!(buf.sample(1).is_err());
        }
    }
    assert_eq!(buf.open_steps(), 15);
}
