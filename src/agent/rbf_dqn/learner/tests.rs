//! Unit tests of the RBF-DQN learner that reach its private parts.

use super::*;
use tch::Kind;

/// The hand-written gradients of the head part against autograd on an independent
/// statement of the formulas (dueling, a bound other than 1, PER weights, Huber loss
/// through torch's own `huber_loss`).
#[test]
fn head_gradients_match_autograd() {
    let (b, n, a) = (6i64, 5i64, 2i64);
    for (dueling, bound, weighted, loss_kind) in [
        (false, 1.0, false, TdLoss::Squared),
        (true, 0.7, true, TdLoss::Squared),
        (false, 1.0, true, TdLoss::Huber),
    ] {
        let delta = 0.3;
        let cfg = RbfDqnConfig {
            num_centroids: n as usize,
            beta: 1.3,
            dueling,
            action_bound: bound,
            loss: loss_kind,
            huber_delta: delta,
            value_hidden: vec![4],
            location_hidden: vec![4],
            ..RbfDqnConfig::default()
        };
        let l = RbfDqn::new(cfg, 2, 1, a as usize, 0).unwrap();
        let mut rng = stream(3, "head-grad-test", 0);
        let mut draw = |len: i64, lo: f32, hi: f32| -> Tensor {
            let v: Vec<f32> = (0..len).map(|_| rng.gen_range(lo..hi)).collect();
            Tensor::of_slice(&v)
        };
        let nv = if dueling { n + 1 } else { n };
        let out_v = draw(b * nv, -2.0, 2.0).reshape(&[b, nv]);
        let out_l = draw(b * n * a, -1.5, 1.5).reshape(&[b, n * a]);
        let actions = draw(b * a, -0.7, 0.7).reshape(&[b, a]);
        let y = draw(b, -1.0, 1.0);
        let weights = weighted.then(|| draw(b, 0.2, 1.0));
        let ov = out_v.copy().set_requires_grad(true);
        let ol = out_l.copy().set_requires_grad(true);
        let mut work = Work {
            value_out: to_vec(&out_v),
            unit: to_vec(&out_l.tanh()),
            ..Work::default()
        };
        let w = weights.as_ref().map(to_vec);
        let (mut dv, mut dl) = (
            vec![0f32; (b * nv) as usize],
            vec![0f32; (b * n * a) as usize],
        );
        let got_loss = l.head_pass(
            &mut work,
            (&to_vec(&actions), &to_vec(&y)),
            w.as_deref(),
            (&mut dv, &mut dl),
        );

        let values = if dueling {
            let adv = ov.narrow(1, 1, n);
            ov.narrow(1, 0, 1) + &adv - adv.mean_dim(&[1i64][..], true, Kind::Float)
        } else {
            ov.shallow_clone()
        };
        let centroids = (ol.tanh() * bound).reshape(&[b, n, a]);
        let q = q_at_actions(&centroids, &values, &actions, 1.3);
        let sq = match loss_kind {
            TdLoss::Squared => (q - &y).square(),
            TdLoss::Huber => q.huber_loss(&y, tch::Reduction::None, delta),
        };
        let loss = match &weights {
            Some(w) => (sq * w).mean(Kind::Float),
            None => sq.mean(Kind::Float),
        };
        loss.backward();
        let close = |name: &str, g: &Tensor, want: &Tensor| {
            let (g, w) = (to_vec(g), to_vec(want));
            let scale = w.iter().fold(0f32, |m, x| m.max(x.abs()));
            assert!(scale > 0.0, "{name}: zero gradient");
            for (x, y) in g.iter().zip(&w) {
                assert!((x - y).abs() <= 1e-5 * scale, "{name}: {x} vs {y}");
            }
        };
        let rel = (got_loss - loss.double_value(&[])).abs();
        assert!(rel <= 1e-6 * loss.double_value(&[]), "loss");
        let d_value_out = Tensor::of_slice(&dv);
        let d_location_out = Tensor::of_slice(&dl);
        close("value output", &d_value_out, &ov.grad().reshape(&[-1]));
        close(
            "location output",
            &d_location_out,
            &ol.grad().reshape(&[-1]),
        );
    }
}

#[test]
fn defaults_are_valid_and_match_the_references() {
    let c = RbfDqnConfig::default();
    c.validate().unwrap();
    assert_eq!(
        (c.num_centroids, c.beta, c.lr, c.lr_location),
        (500, 0.05, 1e-5, 5e-6)
    );
    assert_eq!(
        (c.batch_size, c.updates_per_episode, c.learning_starts),
        (256, 1000, 256)
    );
}

#[test]
fn invalid_values_name_their_key() {
    type Set = fn(&mut RbfDqnConfig);
    let cases: Vec<(Set, &str)> = vec![
        (|c| c.num_centroids = 0, "num_centroids"),
        (|c| c.beta = 0.0, "beta"),
        (|c| c.lr = -1.0, "lr"),
        (|c| c.lr_location = f64::NAN, "lr_location"),
        (|c| c.gamma = 0.0, "gamma"),
        (|c| c.gamma = 1.5, "gamma"),
        (|c| c.dropout = 1.0, "dropout"),
        (|c| c.tau = 0.0, "tau"),
        (|c| c.value_hidden = vec![64, 0], "value_hidden"),
        (|c| c.rmsprop_alpha = 1.0, "rmsprop_alpha"),
        (|c| c.batch_size = 0, "batch_size"),
        (|c| c.noise_std = -0.1, "noise_std"),
        (|c| c.adam_eps = 0.0, "adam_eps"),
    ];
    for (set, key) in cases {
        let mut c = RbfDqnConfig::default();
        set(&mut c);
        let e = c.validate().unwrap_err();
        assert_eq!(e.key, key, "{e}");
        assert!(e.to_string().starts_with(&format!("{key}: ")), "{e}");
    }
    let edge = RbfDqnConfig {
        gamma: 1.0,
        dropout: 0.0,
        ..RbfDqnConfig::default()
    };
    edge.validate().unwrap();
}

#[test]
fn unknown_keys_are_rejected_and_missing_keys_default() {
    let c: RbfDqnConfig = serde_yaml::from_str("num_centroids: 100\nbeta: 1.0\n").unwrap();
    assert_eq!(c.num_centroids, 100);
    assert_eq!(c.lr, 1e-5);
    let e = serde_yaml::from_str::<RbfDqnConfig>("num_centroid: 100\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `num_centroid`"), "{e}");
    let c: RbfDqnConfig = serde_yaml::from_str("exploration: gaussian\n").unwrap();
    assert_eq!(c.exploration, Exploration::Gaussian);
    assert_eq!(c.precision, Precision::F32);
    let c: RbfDqnConfig = serde_yaml::from_str("precision: bf16\n").unwrap();
    assert_eq!(c.precision, Precision::Bf16);
    let e = serde_yaml::from_str::<RbfDqnConfig>("precision: fp16\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown variant `fp16`, expected `f32` or `bf16`"),
        "{e}"
    );
}
