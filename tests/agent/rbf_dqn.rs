//! The RBF-DQN learner: determinism, save/load continuation, exploration, TD errors and
//! IS weights, a learning sanity check on a one-step bandit, and batch errors.

use crate::common;

use panda_rl::agent::nn::layers::Precision;
use panda_rl::agent::nn::rbf_kernel::best_centroids;
use panda_rl::agent::rbf_dqn::{Exploration, RbfDqn, RbfDqnConfig};
use panda_rl::buffer::Batch;
use panda_rl::rng::{stream, Rng};
use panda_rl::store::checkpoint::Checkpoint;
use rand::Rng as _;
use std::sync::Once;

fn setup() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| panda_rl::system::configure_torch_threads(None));
}

const OBS: usize = 5;
const GOAL: usize = 3;
const ACT: usize = 2;

fn small_config() -> RbfDqnConfig {
    RbfDqnConfig {
        num_centroids: 10,
        beta: 1.0,
        lr: 1e-3,
        lr_location: 5e-4,
        value_hidden: vec![32, 32],
        location_hidden: vec![32],
        batch_size: 16,
        ..RbfDqnConfig::default()
    }
}

fn random_batch(rng: &mut Rng, size: usize, per: bool) -> Batch {
    let mut b = common::uniform_batch(
        rng,
        size,
        (OBS, GOAL, ACT),
        |x| {
            if x > 0.0 {
                1.0
            } else {
                0.0
            }
        },
    );
    let mut u = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect() };
    b.done = u(size)
        .iter()
        .map(|&x| if x > 0.6 { 1.0 } else { 0.0 })
        .collect();
    if per {
        b.weights = u(size).iter().map(|&x| 0.55 + 0.45 * x).collect();
    }
    b
}

fn bits(l: &RbfDqn) -> Vec<(String, Vec<u32>)> {
    l.parameter_values()
        .into_iter()
        .map(|(n, v)| (n, v.iter().map(|x| x.to_bits()).collect()))
        .collect()
}

/// Trains for `steps` updates on batches from `batch_seed`, acting in between.
fn run(l: &mut RbfDqn, batch_seed: u64, steps: usize, per: bool) -> (Vec<f64>, Vec<Vec<f32>>) {
    let mut rng = stream(batch_seed, "batches", 0);
    let mut losses = Vec::new();
    let mut actions = Vec::new();
    for step in 0..steps {
        let b = random_batch(&mut rng, 16, per);
        losses.push(l.update(&b).unwrap().loss);
        let input: Vec<f32> = (0..OBS + GOAL).map(|_| rng.gen_range(-1.0..1.0)).collect();
        actions.push(l.act(&input, true, 1 + step as u64 / 2));
        actions.push(l.act(&input, false, 1));
    }
    (losses, actions)
}

#[test]
fn same_seed_same_batches_give_bitwise_identical_parameters() {
    setup();
    for (double_q, dueling, per, precision) in [
        (false, false, false, Precision::F32),
        (true, true, true, Precision::F32),
        (false, false, false, Precision::Bf16),
        (true, true, true, Precision::Bf16),
    ] {
        let cfg = RbfDqnConfig {
            double_q,
            dueling,
            precision,
            ..small_config()
        };
        let mut a = RbfDqn::new(cfg.clone(), OBS, GOAL, ACT, 7).unwrap();
        let mut b = RbfDqn::new(cfg.clone(), OBS, GOAL, ACT, 7).unwrap();
        assert_eq!(bits(&a), bits(&b));
        let ra = run(&mut a, 3, 12, per);
        let rb = run(&mut b, 3, 12, per);
        assert_eq!(ra, rb);
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.gradient_steps(), 12);
        // A different seed gives different networks.
        let c = RbfDqn::new(cfg, OBS, GOAL, ACT, 8).unwrap();
        assert_ne!(bits(&a), bits(&c));
    }
}

#[test]
fn initial_target_is_a_copy_and_updates_move_it() {
    setup();
    let mut l = RbfDqn::new(small_config(), OBS, GOAL, ACT, 1).unwrap();
    let p = l.parameter_values();
    let half = p.len() / 2;
    for (o, t) in p[..half].iter().zip(&p[half..]) {
        assert_eq!(o.0.replacen("online", "target", 1), t.0);
        assert_eq!(o.1, t.1);
    }
    run(&mut l, 1, 3, false);
    let p = l.parameter_values();
    assert!(p[..half].iter().zip(&p[half..]).any(|(o, t)| o.1 != t.1));
}

#[test]
fn bf16_layers_train_differently_from_f32_but_close() {
    setup();
    let run_with = |precision| {
        let cfg = RbfDqnConfig {
            precision,
            ..small_config()
        };
        let mut l = RbfDqn::new(cfg, OBS, GOAL, ACT, 2).unwrap();
        run(&mut l, 4, 6, false).0
    };
    let (f, b) = (run_with(Precision::F32), run_with(Precision::Bf16));
    assert_ne!(f, b);
    for (x, y) in f.iter().zip(&b) {
        // bf16 keeps 8 significant bits; the loss moves by a few parts in a hundred at most.
        assert!(
            (x - y).abs() <= 0.05 * x.abs(),
            "f32 loss {x}, bf16 loss {y}"
        );
    }
}

#[test]
fn a_loaded_learner_continues_bit_for_bit() {
    setup();
    for precision in [Precision::F32, Precision::Bf16] {
        loaded_learner_continues(precision);
    }
}

fn loaded_learner_continues(precision: Precision) {
    let cfg = RbfDqnConfig {
        double_q: true,
        precision,
        ..small_config()
    };
    let mut a = RbfDqn::new(cfg.clone(), OBS, GOAL, ACT, 21).unwrap();
    run(&mut a, 5, 6, true);
    let mut ck = Checkpoint::new();
    a.save(&mut ck, "agent");
    let ck = Checkpoint::from_bytes(&ck.to_bytes(), "memory").unwrap();
    // A learner from another seed takes over the saved state.
    let mut b = RbfDqn::new(cfg.clone(), OBS, GOAL, ACT, 99).unwrap();
    b.load(&ck, "agent").unwrap();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(b.gradient_steps(), 6);
    let ra = run(&mut a, 6, 8, true);
    let rb = run(&mut b, 6, 8, true);
    assert_eq!(ra, rb);
    assert_eq!(bits(&a), bits(&b));
    // Without the optimizer and random state the continuation would differ: a learner with
    // only the network tensors copied diverges.
    let mut c = RbfDqn::new(cfg, OBS, GOAL, ACT, 99).unwrap();
    let mut ck_nets = Checkpoint::new();
    c.save(&mut ck_nets, "agent");
    ck_nets.put("agent/networks", ck.get("agent/networks").unwrap().to_vec());
    c.load(&ck_nets, "agent").unwrap();
    let rc = run(&mut c, 6, 8, true);
    assert_ne!(ra, rc);
}

#[test]
fn load_rejects_another_architecture_and_changes_nothing() {
    setup();
    let a = RbfDqn::new(small_config(), OBS, GOAL, ACT, 1).unwrap();
    let mut ck = Checkpoint::new();
    a.save(&mut ck, "agent");
    let mut b = RbfDqn::new(
        RbfDqnConfig {
            num_centroids: 11,
            ..small_config()
        },
        OBS,
        GOAL,
        ACT,
        2,
    )
    .unwrap();
    let before = bits(&b);
    let e = b.load(&ck, "agent").unwrap_err().to_string();
    assert!(
        e.contains("agent/learner") && e.contains("(5, 3, 2, (10,"),
        "{e}"
    );
    assert_eq!(bits(&b), before);
    let mut c = RbfDqn::new(small_config(), OBS, GOAL, 3, 2).unwrap();
    assert!(c.load(&ck, "agent").is_err());
    let e = b.load(&Checkpoint::new(), "agent").unwrap_err().to_string();
    assert!(e.contains("no section 'agent/learner'"), "{e}");
}

#[test]
fn epsilon_follows_the_schedule() {
    setup();
    let l = RbfDqn::new(small_config(), OBS, GOAL, ACT, 1).unwrap();
    let want = [
        (1, 1.0),
        (10, 0.631),
        (100, 0.398),
        (500, 0.289),
        (1000, 0.251),
        (3000, 0.202),
    ];
    for (episode, eps) in want {
        assert!(
            (l.epsilon(episode) - eps).abs() < 5e-4,
            "episode {episode}: {}",
            l.epsilon(episode)
        );
    }
    assert_eq!(l.epsilon(0), 1.0);
    assert_eq!(l.exploration_value(10), l.epsilon(10));
}

#[test]
fn acting_explores_at_rate_epsilon_and_is_greedy_otherwise() {
    setup();
    let mut l = RbfDqn::new(small_config(), OBS, GOAL, ACT, 3).unwrap();
    let input = vec![0.1f32; OBS + GOAL];
    let greedy = l.act(&input, false, 1);
    // The greedy action is the best centroid.
    let (c, v) = l.centroids_and_values(&input);
    let best = best_centroids(&c, &v, 1, 10, ACT, 1.0);
    assert_eq!(
        greedy,
        c[best.index[0] * ACT..(best.index[0] + 1) * ACT].to_vec()
    );
    // Greedy acting draws no random numbers: the exploring sequence is unchanged by it.
    let mut a = RbfDqn::new(small_config(), OBS, GOAL, ACT, 3).unwrap();
    let mut b = RbfDqn::new(small_config(), OBS, GOAL, ACT, 3).unwrap();
    let _ = b.act(&input, false, 1);
    assert_eq!(a.act(&input, true, 5), b.act(&input, true, 5));
    // Episode 100: epsilon = 0.398; count the non-greedy actions.
    let trials = 4000;
    let random = (0..trials)
        .filter(|_| l.act(&input, true, 100) != greedy)
        .count();
    let rate = random as f64 / trials as f64;
    let eps = l.epsilon(100);
    // 4 standard deviations of a binomial proportion.
    let sd = (eps * (1.0 - eps) / trials as f64).sqrt();
    assert!((rate - eps).abs() < 4.0 * sd, "rate {rate}, epsilon {eps}");
    // Random actions cover [-1, 1]^A.
    let all: Vec<f32> = (0..2000).flat_map(|_| l.act(&input, true, 1)).collect();
    assert!(all.iter().all(|x| (-1.0..=1.0).contains(x)));
    assert!(all.iter().any(|&x| x < -0.95) && all.iter().any(|&x| x > 0.95));
}

#[test]
fn gaussian_exploration_adds_clipped_noise_to_the_greedy_action() {
    setup();
    let std_want = 0.05;
    let cfg = RbfDqnConfig {
        exploration: Exploration::Gaussian,
        noise_std: std_want,
        ..small_config()
    };
    let mut l = RbfDqn::new(cfg, OBS, GOAL, ACT, 4).unwrap();
    let input = vec![-0.3f32; OBS + GOAL];
    let greedy = l.act(&input, false, 1);
    let n = 4000;
    let mut sum = [0f64; ACT];
    let mut sq = [0f64; ACT];
    for _ in 0..n {
        let a = l.act(&input, true, 1);
        for k in 0..ACT {
            assert!((-1.0..=1.0).contains(&a[k]));
            let d = f64::from(a[k] - greedy[k]);
            sum[k] += d;
            sq[k] += d * d;
        }
    }
    for k in 0..ACT {
        // Centroids of an untrained net lie within tanh(1.1) of 0: clipping is > 4 std away.
        assert!(1.0 - greedy[k].abs() > 4.0 * std_want as f32, "{greedy:?}");
        let mean = sum[k] / n as f64;
        let std = (sq[k] / n as f64 - mean * mean).sqrt();
        // 4 standard errors of the mean and of the standard deviation.
        let n = n as f64;
        assert!(mean.abs() < 4.0 * std_want / n.sqrt(), "mean {mean}");
        assert!(
            (std - std_want).abs() < 4.0 * std_want / (2.0 * n).sqrt(),
            "std {std}"
        );
    }
    assert_eq!(l.exploration_value(50), std_want);
}

/// Without dropout the TD errors and the loss can be recomputed from the public API:
/// y = r + gamma (1 - done) max_j Q(s', a_j) (target = online before the first step).
#[test]
fn td_errors_and_weighted_loss_match_an_independent_computation() {
    setup();
    for apply in [true, false] {
        let cfg = RbfDqnConfig {
            dropout: 0.0,
            ..small_config()
        };
        let mut l = RbfDqn::new(cfg, OBS, GOAL, ACT, 9).unwrap();
        let mut b = random_batch(&mut stream(1, "td", 0), 16, true);
        assert!(b.weights.iter().any(|&w| w != 1.0));
        if !apply {
            // What the buffer hands out without PER.
            b.weights.clear();
        }
        let mut want_td = Vec::new();
        for i in 0..b.size {
            let row = |o: &[f32]| {
                let mut x = o[i * OBS..(i + 1) * OBS].to_vec();
                x.extend_from_slice(&b.desired_goal[i * GOAL..(i + 1) * GOAL]);
                x
            };
            let (c, v) = l.centroids_and_values(&row(&b.next_obs));
            let next = best_centroids(&c, &v, 1, 10, ACT, 1.0).q[0];
            let y = b.reward[i] + 0.99 * (1.0 - b.done[i]) * next;
            let q = l.q_values(&row(&b.obs), &b.action[i * ACT..(i + 1) * ACT])[0];
            want_td.push((y - q).abs());
        }
        let out = l.update(&b).unwrap();
        for (g, w) in out.td_errors.iter().zip(&want_td) {
            assert!((g - w).abs() <= 1e-5 * w.max(1.0), "td {g} vs {w}");
        }
        let n = b.size as f64;
        let loss: f64 = if apply {
            want_td
                .iter()
                .zip(&b.weights)
                .map(|(t, w)| f64::from(*w) * f64::from(*t).powi(2))
                .sum::<f64>()
                / n
        } else {
            want_td.iter().map(|t| f64::from(*t).powi(2)).sum::<f64>() / n
        };
        assert!(
            (out.loss - loss).abs() <= 1e-5 * loss,
            "apply {apply}: {} vs {loss}",
            out.loss
        );
    }
}

fn bandit_reward(a: &[f32]) -> f32 {
    const BEST: [f32; 2] = [0.5, -0.3];
    1.0 - ((a[0] - BEST[0]).powi(2) + (a[1] - BEST[1]).powi(2))
}

/// RMS error of the learned Q(s, a) against the bandit reward over random actions.
fn bandit_fit(l: &RbfDqn, rng: &mut Rng) -> f64 {
    let actions: Vec<f32> = (0..2000).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let q = l.q_values(&[0.0], &actions);
    let se: f64 = q
        .iter()
        .zip(actions.chunks(ACT))
        .map(|(&q, a)| f64::from(q - bandit_reward(a)).powi(2))
        .sum();
    (se / q.len() as f64).sqrt()
}

/// A one-step bandit: reward 1 - ||a - a*||^2 with a* = (0.5, -0.3), every step terminal,
/// actions uniform. After training Q fits the reward and the greedy action is near a*.
#[test]
fn learns_a_one_step_bandit() {
    setup();
    let cfg = RbfDqnConfig {
        num_centroids: 32,
        beta: 4.0,
        lr: 1e-3,
        lr_location: 1e-3,
        dropout: 0.0,
        value_hidden: vec![64, 64],
        location_hidden: vec![64],
        ..RbfDqnConfig::default()
    };
    let mut l = RbfDqn::new(cfg, 1, 0, ACT, 5).unwrap();
    let mut rng = stream(5, "bandit", 0);
    let fit_before = bandit_fit(&l, &mut rng);
    let size = 128;
    for _ in 0..600 {
        let action: Vec<f32> = (0..size * ACT).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let reward = action.chunks(ACT).map(bandit_reward).collect();
        let b = Batch {
            size,
            obs_dim: 1,
            goal_dim: 0,
            action_dim: ACT,
            obs: vec![0.0; size],
            next_obs: vec![0.0; size],
            desired_goal: vec![],
            action,
            reward,
            done: vec![1.0; size],
            weights: vec![1.0; size],
            indices: vec![0; size],
            relabelled: vec![false; size],
        };
        l.update(&b).unwrap();
    }
    let fit_after = bandit_fit(&l, &mut rng);
    let a = l.act(&[0.0], false, 1);
    let dist = (1.0 - bandit_reward(&a)).sqrt();
    println!("Q fit RMS {fit_before:.3} -> {fit_after:.3}; greedy {a:?}, {dist:.3} from a*");
    assert!(fit_before > 0.5 && fit_after < 0.1);
    assert!(
        dist < 0.2,
        "greedy action {a:?} is {dist} from the best action"
    );
}

#[test]
fn mismatched_batches_are_clear_errors() {
    setup();
    let mut l = RbfDqn::new(small_config(), OBS, GOAL, ACT, 1).unwrap();
    let good = random_batch(&mut stream(1, "bad", 0), 4, false);
    let mut b = good.clone();
    b.reward.pop();
    let e = l.update(&b).unwrap_err().to_string();
    assert_eq!(e, "rbf_dqn update: batch.reward has 3 values, expected 4");
    let mut b = good.clone();
    b.action_dim = 3;
    let e = l.update(&b).unwrap_err().to_string();
    assert!(e.contains("do not match"), "{e}");
    let e = l.update(&Batch::default()).unwrap_err().to_string();
    assert!(e.contains("empty batch"), "{e}");
    let mut b = good;
    b.weights.clear();
    l.update(&b).unwrap();
}

#[test]
fn new_rejects_bad_config_and_dims() {
    let e = RbfDqn::new(
        RbfDqnConfig {
            beta: -1.0,
            ..small_config()
        },
        OBS,
        GOAL,
        ACT,
        1,
    )
    .unwrap_err();
    assert_eq!(e.key, "beta");
    assert_eq!(
        RbfDqn::new(small_config(), OBS, GOAL, 0, 1)
            .unwrap_err()
            .key,
        "action_dim"
    );
    assert_eq!(
        RbfDqn::new(small_config(), 0, 0, 2, 1).unwrap_err().key,
        "obs_dim"
    );
}

#[test]
fn centroids_and_random_actions_respect_the_action_bound() {
    setup();
    let cfg = RbfDqnConfig {
        action_bound: 0.5,
        ..small_config()
    };
    let mut l = RbfDqn::new(cfg, OBS, GOAL, ACT, 6).unwrap();
    run(&mut l, 2, 3, false);
    let input = vec![0.2f32; OBS + GOAL];
    let (c, _) = l.centroids_and_values(&input);
    assert!(c.iter().all(|x| x.abs() <= 0.5));
    let acts: Vec<f32> = (0..500).flat_map(|_| l.act(&input, true, 1)).collect();
    assert!(acts.iter().all(|x| x.abs() <= 0.5));
    assert!(acts.iter().any(|x| x.abs() > 0.45));
}

/// The run loop moves learners across threads (the Agent trait requires Send).
#[test]
fn the_learner_is_send() {
    fn send<T: Send>() {}
    send::<RbfDqn>();
}
