//! RBF-DQN's fused RMSprop + Polyak pass against LibTorch's own tensor operations (bit for bit
//! on AVX2 CPUs, where LibTorch's kernels fuse the multiply-adds), an f64 hand computation and
//! itself on every kernel path, its saved state (interchangeable with `optim::RmsProp`'s), and
//! its checks on the tensors it is given.

use panda_rl::agent::nn::nets::to_vec;
use panda_rl::agent::nn::optim::{ParamGroup, RmsProp};
use panda_rl::agent::nn::rbf_kernel::KernelPath;
use panda_rl::agent::rbf_dqn::FusedRmsProp;
use panda_rl::rng::stream;
use panda_rl::store::checkpoint::Checkpoint;
use rand::Rng as _;
use tch::Tensor;

fn bits(t: &Tensor) -> Vec<u32> {
    to_vec(t).iter().map(|x| x.to_bits()).collect()
}

fn random(rng: &mut panda_rl::rng::Rng, shape: &[i64], scale: f32) -> Tensor {
    let n: i64 = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|_| scale * rng.gen_range(-1.0f32..1.0))
        .collect();
    Tensor::of_slice(&v).reshape(shape)
}

/// Shapes whose lengths are not multiples of any vector width, in two groups.
const SHAPES: [&[&[i64]]; 2] = [&[&[37, 29], &[37]], &[&[1037], &[3, 5, 7]]];
const LRS: [f64; 2] = [1e-3, 3e-5];
const ALPHA: f64 = 0.99;
const EPS: f64 = 1e-8;
const TAU: f64 = 0.005;

struct Case {
    params: Vec<Vec<Tensor>>,
    targets: Vec<Vec<Tensor>>,
    grads: Vec<Vec<Vec<Tensor>>>,
}

fn case(seed: u64, steps: usize) -> Case {
    let mut rng = stream(seed, "fused-rmsprop-test", 0);
    let mut draw = |scale: f32| -> Vec<Vec<Tensor>> {
        SHAPES
            .iter()
            .map(|g| g.iter().map(|s| random(&mut rng, s, scale)).collect())
            .collect()
    };
    let params = draw(1.0);
    let targets = draw(1.0);
    // Gradients over several orders of magnitude, so sqrt(v) is near eps for some.
    let grads = (0..steps).map(|k| draw([1.0, 1e-3, 1e-7][k % 3])).collect();
    Case {
        params,
        targets,
        grads,
    }
}

fn copies(ts: &[Vec<Tensor>]) -> Vec<Vec<Tensor>> {
    ts.iter()
        .map(|g| g.iter().map(Tensor::copy).collect())
        .collect()
}

fn fused(params: &[Vec<Tensor>]) -> FusedRmsProp {
    FusedRmsProp::new(
        params
            .iter()
            .zip(LRS)
            .map(|(g, lr)| (g.iter().map(Tensor::shallow_clone).collect(), lr))
            .collect(),
        ALPHA,
        EPS,
    )
}

/// torch.optim.RMSprop's step, as its single-tensor code writes it, in LibTorch's operations:
/// square_avg.mul_(alpha).addcmul_(g, g, value=1-alpha); avg = square_avg.sqrt().add_(eps);
/// p.addcdiv_(g, avg, value=-lr) (tch's addcmul_/addcdiv_ take no value: the value is
/// multiplied into the first factor first, as the kernels do); then target.lerp_(p, tau).
fn torch_step(p: &Tensor, v: &Tensor, g: &Tensor, t: &Tensor, lr: f64) {
    let (mut p, mut v, mut t) = (p.shallow_clone(), v.shallow_clone(), t.shallow_clone());
    let _ = v.g_mul_scalar_(ALPHA);
    let _ = v.addcmul_(&(g * (1.0 - ALPHA)), g);
    let mut avg = v.sqrt();
    let _ = avg.g_add_scalar_(EPS);
    let _ = p.addcdiv_(&(g * -lr), &avg);
    let _ = t.lerp_(&p, TAU);
}

/// LibTorch picks its AVX2 kernels (with contracted multiply-adds) on such CPUs.
fn torch_fuses_multiply_adds() -> bool {
    KernelPath::Avx2Fma.is_available()
}

#[test]
fn fused_step_has_the_bits_of_torchs_operations() {
    if !torch_fuses_multiply_adds() {
        eprintln!("skipped: no AVX2+FMA, LibTorch's default kernels round differently");
        return;
    }
    let steps = 6;
    let c = case(3, steps);
    let (p_ref, t_ref) = (copies(&c.params), copies(&c.targets));
    let v_ref: Vec<Vec<Tensor>> = c
        .params
        .iter()
        .map(|g| g.iter().map(Tensor::zeros_like).collect())
        .collect();
    let mut opt = fused(&c.params);
    for grads in &c.grads {
        opt.step_with(grads, Some((&c.targets, TAU)));
        for (gi, lr) in LRS.iter().enumerate() {
            for pi in 0..c.params[gi].len() {
                torch_step(
                    &p_ref[gi][pi],
                    &v_ref[gi][pi],
                    &grads[gi][pi],
                    &t_ref[gi][pi],
                    *lr,
                );
            }
        }
    }
    assert_eq!(opt.steps(), steps as u64);
    for gi in 0..2 {
        for pi in 0..c.params[gi].len() {
            assert_eq!(
                bits(&c.params[gi][pi]),
                bits(&p_ref[gi][pi]),
                "param {gi}/{pi}"
            );
            assert_eq!(
                bits(&c.targets[gi][pi]),
                bits(&t_ref[gi][pi]),
                "target {gi}/{pi}"
            );
        }
    }
}

#[test]
fn fused_step_matches_an_f64_hand_computation() {
    let c = case(5, 4);
    let want_p: Vec<Vec<Vec<f64>>> = c
        .params
        .iter()
        .map(|g| {
            g.iter()
                .map(|t| to_vec(t).iter().map(|&x| f64::from(x)).collect())
                .collect()
        })
        .collect();
    let mut want_t = want_p.clone();
    for (gi, g) in c.targets.iter().enumerate() {
        for (pi, t) in g.iter().enumerate() {
            want_t[gi][pi] = to_vec(t).iter().map(|&x| f64::from(x)).collect();
        }
    }
    let mut want_p = want_p;
    let mut v: Vec<Vec<Vec<f64>>> = want_p
        .iter()
        .map(|g| g.iter().map(|p| vec![0.0; p.len()]).collect())
        .collect();
    let mut opt = fused(&c.params);
    for grads in &c.grads {
        opt.step_with(grads, Some((&c.targets, TAU)));
        for gi in 0..2 {
            for pi in 0..want_p[gi].len() {
                let g = to_vec(&grads[gi][pi]);
                for i in 0..g.len() {
                    let gx = f64::from(g[i]);
                    let vx = &mut v[gi][pi][i];
                    *vx = ALPHA * *vx + (1.0 - ALPHA) * gx * gx;
                    want_p[gi][pi][i] -= LRS[gi] * gx / (vx.sqrt() + EPS);
                    want_t[gi][pi][i] += TAU * (want_p[gi][pi][i] - want_t[gi][pi][i]);
                }
            }
        }
    }
    let mut moved = 0;
    for gi in 0..2 {
        for pi in 0..want_p[gi].len() {
            for (got, want) in [
                (to_vec(&c.params[gi][pi]), &want_p[gi][pi]),
                (to_vec(&c.targets[gi][pi]), &want_t[gi][pi]),
            ] {
                for (&x, &w) in got.iter().zip(want.iter()) {
                    // A few f32 roundings per step on values of order 1.
                    assert!((f64::from(x) - w).abs() <= 1e-6, "got {x}, want {w}");
                }
            }
            moved += to_vec(&c.params[gi][pi])
                .iter()
                .zip(&to_vec(&copies(&case(5, 0).params)[gi][pi]))
                .filter(|(a, b)| a != b)
                .count();
        }
    }
    assert!(moved > 1000, "the step moved only {moved} parameters");
}

/// Without targets the step is RMSprop alone; its state saves into `optim::RmsProp`'s
/// sections, either loads the other's, and a resumed optimizer continues bit for bit.
#[test]
fn fused_state_round_trips_and_is_optim_rmsprops_format() {
    let c = case(7, 5);
    let mut a = fused(&c.params);
    for grads in &c.grads[..2] {
        a.step_with(grads, None);
    }
    let mut ck = Checkpoint::new();
    a.save(&mut ck, "opt");
    let ck = Checkpoint::from_bytes(&ck.to_bytes(), "mem").unwrap();
    let pb = copies(&c.params);
    let mut b = fused(&pb);
    b.load(&ck, "opt").unwrap();
    assert_eq!(b.steps(), 2);
    let fresh = copies(&c.params);
    let mut f = fused(&fresh);
    for grads in &c.grads[2..] {
        a.step_with(grads, None);
        b.step_with(grads, None);
        f.step_with(grads, None);
    }
    for (resumed, original) in pb.iter().flatten().zip(c.params.iter().flatten()) {
        assert_eq!(bits(resumed), bits(original));
    }
    assert_ne!(
        bits(&c.params[1][0]),
        bits(&fresh[1][0]),
        "the state matters"
    );

    // optim::RmsProp reads the fused optimizer's sections, and the reverse.
    let groups = |ps: &[Vec<Tensor>]| -> Vec<ParamGroup> {
        ps.iter()
            .zip(LRS)
            .map(|(g, lr)| ParamGroup::new(g.iter().map(Tensor::shallow_clone).collect(), lr))
            .collect()
    };
    let mut plain = RmsProp::new(groups(&copies(&c.params)), ALPHA, EPS);
    plain.load(&ck, "opt").unwrap();
    assert_eq!(plain.steps(), 2);
    let mut ck2 = Checkpoint::new();
    plain.save(&mut ck2, "opt");
    let mut d = fused(&copies(&c.params));
    d.load(&ck2, "opt").unwrap();
    assert_eq!(d.steps(), 2);
}

#[test]
fn fused_load_rejects_other_shapes_and_kinds_and_changes_nothing() {
    let c = case(9, 1);
    let mut a = fused(&c.params);
    a.step_with(&c.grads[0], None);
    let mut other = FusedRmsProp::new(vec![(vec![Tensor::of_slice(&[1.0f32])], 0.1)], ALPHA, EPS);
    let mut ck = Checkpoint::new();
    a.save(&mut ck, "opt");
    let e = other.load(&ck, "opt").unwrap_err().to_string();
    assert!(e.contains("opt/meta") && e.contains("shapes"), "{e}");
    let mut ck = Checkpoint::new();
    panda_rl::agent::nn::optim::Adam::new(groups_of(&c.params), 0.9, 0.999, 1e-8)
        .save(&mut ck, "opt");
    let before = a.steps();
    let e = a.load(&ck, "opt").unwrap_err().to_string();
    assert!(e.contains("adam") && e.contains("rmsprop"), "{e}");
    assert_eq!(a.steps(), before);
}

fn groups_of(ps: &[Vec<Tensor>]) -> Vec<ParamGroup> {
    ps.iter()
        .zip(LRS)
        .map(|(g, lr)| ParamGroup::new(g.iter().map(Tensor::shallow_clone).collect(), lr))
        .collect()
}

/// Every kernel path this CPU has gives the baseline path's bits, with and without targets.
#[test]
fn fused_step_is_the_same_on_every_path() {
    let c = case(11, 3);
    let mut runs = Vec::new();
    for path in KernelPath::available() {
        let (params, targets) = (copies(&c.params), copies(&c.targets));
        let mut opt = fused(&params);
        for (k, grads) in c.grads.iter().enumerate() {
            let t = (k != 1).then_some((&targets[..], TAU));
            opt.step_with_on(path, grads, t);
        }
        let all: Vec<Vec<u32>> = params.iter().chain(&targets).flatten().map(bits).collect();
        runs.push((path, all));
    }
    for (path, all) in &runs[1..] {
        assert!(
            *all == runs[0].1,
            "{} differs from the baseline path",
            path.name()
        );
    }
    assert_ne!(
        runs[0].1,
        copies(&c.params)
            .iter()
            .chain(&c.targets)
            .flatten()
            .map(bits)
            .collect::<Vec<_>>()
    );
}

#[test]
#[should_panic(expected = "share memory")]
fn fused_step_refuses_aliased_tensors() {
    let p = Tensor::of_slice(&[1.0f32, 2.0, 3.0]);
    let mut opt = FusedRmsProp::new(vec![(vec![p.shallow_clone()], 0.1)], ALPHA, EPS);
    // The gradient is the parameter itself.
    opt.step_with(&[vec![p.shallow_clone()]], None);
}

#[test]
#[should_panic(expected = "contiguous")]
fn fused_step_refuses_strided_tensors() {
    let p = Tensor::of_slice(&[1.0f32, 2.0, 3.0, 4.0]).reshape(&[2, 2]);
    let g = Tensor::of_slice(&[1.0f32, 2.0, 3.0, 4.0])
        .reshape(&[2, 2])
        .tr();
    let mut opt = FusedRmsProp::new(vec![(vec![p], 0.1)], ALPHA, EPS);
    opt.step_with(&[vec![g]], None);
}
