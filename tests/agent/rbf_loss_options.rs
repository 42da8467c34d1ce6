//! RBF-DQN's loss options for the sensitivity study: the Huber loss against an independent
//! computation from the TD errors, and gradient-norm clipping.

use crate::common;

use panda_rl::agent::rbf_dqn::{RbfDqn, RbfDqnConfig, TdLoss};
use panda_rl::buffer::Batch;
use panda_rl::rng::{stream, Rng};

const OBS: usize = 5;
const GOAL: usize = 3;
const ACT: usize = 2;

fn config() -> RbfDqnConfig {
    panda_rl::system::configure_torch_threads(None);
    RbfDqnConfig {
        num_centroids: 10,
        beta: 1.0,
        lr: 1e-3,
        lr_location: 5e-4,
        value_hidden: vec![32, 32],
        location_hidden: vec![32],
        batch_size: 16,
        dropout: 0.0,
        ..RbfDqnConfig::default()
    }
}

fn batch(rng: &mut Rng, size: usize) -> Batch {
    // Rewards of +-3 give TD errors on both sides of a Huber delta of 1.
    common::uniform_batch(rng, size, (OBS, GOAL, ACT), |x| 3.0 * x)
}

#[test]
fn huber_loss_is_quadratic_inside_delta_and_linear_outside() {
    let b = batch(&mut stream(4, "huber", 0), 32);
    let mut squared = RbfDqn::new(config(), OBS, GOAL, ACT, 5).unwrap();
    let out_sq = squared.update(&b).unwrap();
    let delta = 1.0;
    let cfg = RbfDqnConfig {
        loss: TdLoss::Huber,
        huber_delta: delta,
        ..config()
    };
    let mut huber = RbfDqn::new(cfg, OBS, GOAL, ACT, 5).unwrap();
    let out = huber.update(&b).unwrap();
    // Same initial nets: the same TD errors, both regimes present.
    assert_eq!(out.td_errors, out_sq.td_errors);
    let d: Vec<f64> = out.td_errors.iter().map(|&x| f64::from(x)).collect();
    assert!(
        d.iter().any(|&x| x < delta) && d.iter().any(|&x| x > delta),
        "{d:?}"
    );
    let want = d
        .iter()
        .map(|&a| {
            if a <= delta {
                0.5 * a * a
            } else {
                delta * (a - 0.5 * delta)
            }
        })
        .sum::<f64>()
        / d.len() as f64;
    assert!(
        (out.loss - want).abs() <= 1e-5 * want,
        "{} vs {want}",
        out.loss
    );
    let mse = d.iter().map(|a| a * a).sum::<f64>() / d.len() as f64;
    assert!((out_sq.loss - mse).abs() <= 1e-5 * mse);
}

fn moved(cfg: RbfDqnConfig) -> f64 {
    let b = batch(&mut stream(6, "clip", 0), 16);
    let mut l = RbfDqn::new(cfg, OBS, GOAL, ACT, 7).unwrap();
    let before = l.parameter_values();
    l.update(&b).unwrap();
    let after = l.parameter_values();
    before
        .iter()
        .zip(&after)
        .flat_map(|((_, x), (_, y))| x.iter().zip(y).map(|(a, b)| f64::from((a - b).abs())))
        .fold(0.0, f64::max)
}

#[test]
fn gradient_clipping_shrinks_the_step_and_bad_values_are_refused() {
    // RMSprop's first step is lr * g / (sqrt((1 - alpha) g^2) + eps): unchanged by scaling g,
    // unless g is clipped so small that eps (1e-8) dominates.
    let free = moved(config());
    let loose = moved(RbfDqnConfig {
        max_grad_norm: Some(1e6),
        ..config()
    });
    let tight = moved(RbfDqnConfig {
        max_grad_norm: Some(1e-12),
        ..config()
    });
    assert!(free > 1e-4, "{free}");
    assert_eq!(
        loose, free,
        "a norm bound above the gradient's changes nothing"
    );
    assert!(tight < free * 1e-2, "clipped {tight} vs free {free}");
    for bad in [
        RbfDqnConfig {
            max_grad_norm: Some(0.0),
            ..config()
        },
        RbfDqnConfig {
            huber_delta: -1.0,
            ..config()
        },
    ] {
        assert!(RbfDqn::new(bad, OBS, GOAL, ACT, 1).is_err());
    }
}
