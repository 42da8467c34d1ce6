//! Our RMSprop and Adam against hand computations of PyTorch's update rules, their saved state,
//! and the Polyak / hard target updates.

use panda_rl::agent::nn::nets::{hard_update, polyak_update, to_vec, Init, Mlp};
use panda_rl::agent::nn::optim::{Adam, ParamGroup, RmsProp};
use panda_rl::rng::stream;
use panda_rl::store::checkpoint::Checkpoint;
use tch::{Kind, Tensor};

fn param(values: &[f32]) -> Tensor {
    Tensor::of_slice(values).set_requires_grad(true)
}

/// Sets the gradient of `p` to `g` (loss = sum(p * g)).
fn set_grad(p: &Tensor, g: &[f32]) {
    let mut p = p.shallow_clone();
    p.zero_grad();
    (&p * Tensor::of_slice(g)).sum(Kind::Float).backward();
}

fn close(got: &[f32], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        let err = (f64::from(*g) - w).abs() / w.abs().max(1e-12);
        assert!(err <= tol, "got {g}, want {w} (relative error {err:e})");
    }
}

#[test]
fn rmsprop_step_matches_hand_computation() {
    let p0 = [0.5f32, -1.25, 2.0];
    let q0 = [3.0f32, -0.75];
    let (gp, gq) = ([0.1f32, -2.0, 0.003], [1.5f32, -0.25]);
    let (lr_p, lr_q, alpha, eps) = (1e-2, 5e-3, 0.99, 1e-8);
    let p = param(&p0);
    let q = param(&q0);
    let mut opt = RmsProp::new(
        vec![
            ParamGroup::new(vec![p.shallow_clone()], lr_p),
            ParamGroup::new(vec![q.shallow_clone()], lr_q),
        ],
        alpha,
        eps,
    );
    // Two steps with different gradients: the second uses the running average.
    let gp2 = [-0.4f32, 0.5, 0.0];
    let mut v = [0f64; 3];
    let mut want = p0.map(f64::from).to_vec();
    for g in [gp, gp2] {
        opt.zero_grad();
        set_grad(&p, &g);
        set_grad(&q, &gq);
        opt.step();
        for i in 0..3 {
            let gi = f64::from(g[i]);
            v[i] = alpha * v[i] + (1.0 - alpha) * gi * gi;
            want[i] -= lr_p * gi / (v[i].sqrt() + eps);
        }
    }
    close(&to_vec(&p), &want, 1e-6);
    // The second group used its own learning rate (two identical gradients).
    let mut vq = [0f64; 2];
    let mut want_q = q0.map(f64::from).to_vec();
    for _ in 0..2 {
        for i in 0..2 {
            let gi = f64::from(gq[i]);
            vq[i] = alpha * vq[i] + (1.0 - alpha) * gi * gi;
            want_q[i] -= lr_q * gi / (vq[i].sqrt() + eps);
        }
    }
    close(&to_vec(&q), &want_q, 1e-6);
    assert_eq!(opt.steps(), 2);
}

#[test]
fn adam_steps_match_hand_computation() {
    let p0 = [0.3f32, -0.7, 1.1, 0.0];
    let grads = [
        [0.2f32, -1.0, 0.05, 3.0],
        [-0.1, -0.5, 0.4, 2.0],
        [0.3, 0.2, -0.2, 1.0],
    ];
    let (lr, b1, b2, eps) = (1e-3, 0.9, 0.999, 1e-8);
    let p = param(&p0);
    let mut opt = Adam::new(
        vec![ParamGroup::new(vec![p.shallow_clone()], lr)],
        b1,
        b2,
        eps,
    );
    let mut m = [0f64; 4];
    let mut v = [0f64; 4];
    let mut want = p0.map(f64::from).to_vec();
    for (t, g) in grads.iter().enumerate() {
        opt.zero_grad();
        set_grad(&p, g);
        opt.step();
        let t = (t + 1) as i32;
        for i in 0..4 {
            let gi = f64::from(g[i]);
            m[i] = b1 * m[i] + (1.0 - b1) * gi;
            v[i] = b2 * v[i] + (1.0 - b2) * gi * gi;
            let step = lr / (1.0 - b1.powi(t));
            let denom = v[i].sqrt() / (1.0 - b2.powi(t)).sqrt() + eps;
            want[i] -= step * m[i] / denom;
        }
    }
    close(&to_vec(&p), &want, 1e-6);
}

#[test]
fn parameters_without_gradient_are_left_alone() {
    let p = param(&[1.0, 2.0]);
    let q = param(&[3.0]);
    let mut opt = RmsProp::new(
        vec![ParamGroup::new(
            vec![p.shallow_clone(), q.shallow_clone()],
            0.1,
        )],
        0.99,
        1e-8,
    );
    set_grad(&p, &[1.0, 1.0]);
    opt.step();
    assert_eq!(to_vec(&q), vec![3.0]);
    assert_ne!(to_vec(&p), vec![1.0, 2.0]);
}

enum Opt {
    Rms(RmsProp),
    Adam(Adam),
}

impl Opt {
    fn new(adam: bool, p: &Tensor) -> Opt {
        let groups = vec![ParamGroup::new(vec![p.shallow_clone()], 1e-2)];
        if adam {
            Opt::Adam(Adam::new(groups, 0.9, 0.999, 1e-8))
        } else {
            Opt::Rms(RmsProp::new(groups, 0.99, 1e-8))
        }
    }
    fn step(&mut self) {
        match self {
            Opt::Rms(o) => o.step(),
            Opt::Adam(o) => o.step(),
        }
    }
    fn save(&self, ck: &mut Checkpoint) {
        match self {
            Opt::Rms(o) => o.save(ck, "opt"),
            Opt::Adam(o) => o.save(ck, "opt"),
        }
    }
    fn load(&mut self, ck: &Checkpoint) {
        match self {
            Opt::Rms(o) => o.load(ck, "opt").unwrap(),
            Opt::Adam(o) => o.load(ck, "opt").unwrap(),
        }
    }
}

/// A saved and reloaded optimizer continues with the same bits as the original.
#[test]
fn optimizer_state_round_trips() {
    let bits = |t: &Tensor| to_vec(t).iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for adam in [false, true] {
        let pa = param(&[1.0, -2.0, 0.5]);
        let mut a = Opt::new(adam, &pa);
        for g in [[0.3f32, -0.1, 2.0], [0.2, 0.4, -1.0]] {
            set_grad(&pa, &g);
            a.step();
        }
        let mut ck = Checkpoint::new();
        a.save(&mut ck);
        let ck = Checkpoint::from_bytes(&ck.to_bytes(), "mem").unwrap();
        let pb = param(&to_vec(&pa));
        let mut b = Opt::new(adam, &pb);
        b.load(&ck);
        let fresh = param(&to_vec(&pa));
        let mut c = Opt::new(adam, &fresh);
        for g in [[-0.5f32, 0.1, 0.7], [1.0, 1.0, 1.0]] {
            for (p, o) in [(&pa, &mut a), (&pb, &mut b), (&fresh, &mut c)] {
                set_grad(p, &g);
                o.step();
            }
        }
        assert_eq!(bits(&pa), bits(&pb), "adam {adam}");
        // Without the state the continuation differs (the test can tell).
        assert_ne!(bits(&pa), bits(&fresh), "adam {adam}");
    }
}

#[test]
fn optimizer_load_rejects_other_shapes_and_kinds() {
    let mut ck = Checkpoint::new();
    RmsProp::new(
        vec![ParamGroup::new(vec![param(&[1.0, 2.0])], 0.1)],
        0.99,
        1e-8,
    )
    .save(&mut ck, "opt");
    let mut other = RmsProp::new(vec![ParamGroup::new(vec![param(&[1.0])], 0.1)], 0.99, 1e-8);
    let e = other.load(&ck, "opt").unwrap_err().to_string();
    assert!(e.contains("opt/meta") && e.contains("shapes"), "{e}");
    let mut adam = Adam::new(
        vec![ParamGroup::new(vec![param(&[1.0, 2.0])], 0.1)],
        0.9,
        0.999,
        1e-8,
    );
    let e = adam.load(&ck, "opt").unwrap_err().to_string();
    assert!(e.contains("rmsprop") && e.contains("adam"), "{e}");
    let e = adam.load(&ck, "nothing").unwrap_err().to_string();
    assert!(e.contains("no section 'nothing/meta'"), "{e}");
}

/// target <- target + tau (online - target), elementwise in f32: every parameter moves by
/// exactly tau of its distance to the online one.
#[test]
fn polyak_moves_parameters_by_exactly_tau() {
    let online = Mlp::new(
        &[5, 7, 3],
        |_| Init::TorchDefault,
        &mut stream(1, "polyak", 0),
    );
    let target = Mlp::new(
        &[5, 7, 3],
        |_| Init::TorchDefault,
        &mut stream(2, "polyak", 0),
    );
    let tau = 0.005f64;
    let before: Vec<Vec<f32>> = target.parameters().iter().map(to_vec).collect();
    polyak_update(&target, &online, tau);
    for ((t, o), b) in target
        .parameters()
        .iter()
        .zip(online.parameters())
        .zip(&before)
    {
        let (t, o) = (to_vec(t), to_vec(&o));
        for i in 0..t.len() {
            let want = b[i] + (o[i] - b[i]) * tau as f32;
            assert_eq!(t[i].to_bits(), want.to_bits());
            let moved = f64::from(t[i]) - f64::from(b[i]);
            let dist = f64::from(o[i]) - f64::from(b[i]);
            assert!((moved - tau * dist).abs() <= 1e-7 * b[i].abs().max(1e-3) as f64);
        }
    }
    // tau = 1 is a hard copy; hard_update copies exactly.
    let other = Mlp::new(
        &[5, 7, 3],
        |_| Init::TorchDefault,
        &mut stream(3, "polyak", 0),
    );
    hard_update(&other, &online);
    for (a, b) in other.parameters().iter().zip(online.parameters()) {
        assert_eq!(to_vec(a), to_vec(&b));
    }
}
