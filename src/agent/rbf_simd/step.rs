//! The fused RMSprop + Polyak pass (see `rbf_dqn::fused`): a loop over tensor memory as Rust
//! slices, compiled for AVX2+FMA and for the baseline, chosen at run time (same bits).

use super::KernelPath;

/// The scalars of one fused RMSprop step (PyTorch's formula and roundings, see
/// `rbf_dqn::fused`), with an optional Polyak rate for the target copy.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RmsPropScalars {
    pub alpha: f32,
    pub one_minus_alpha: f32,
    pub eps: f32,
    pub neg_lr: f32,
    pub tau: Option<f32>,
}

/// The RMSprop step and the Polyak update on slices, one pass, with the multiply-adds fused
/// as Debian's LibTorch fuses them in `addcmul_` and `lerp_` on AVX2 (measured there):
/// v <- fma((1 - alpha) g, g, alpha v); p <- p + ((-lr) g) / (sqrt(v) + eps);
/// t <- fma(tau, p - t, t) with the new p. Every path gives the same bits (fma is exact).
pub(crate) fn rmsprop_polyak_slices(
    path: KernelPath,
    p: &mut [f32],
    g: &[f32],
    v: &mut [f32],
    t: Option<&mut [f32]>,
    c: RmsPropScalars,
) {
    assert!(g.len() == p.len() && v.len() == p.len());
    if let Some(t) = &t {
        assert_eq!(t.len(), p.len());
    }
    assert!(
        path.is_available(),
        "fused step: this CPU cannot run the {} path",
        path.name()
    );
    match path {
        // SAFETY: the CPU has AVX2 and FMA (checked in the guard), the only requirement of
        // the function; the lengths were asserted above.
        #[cfg(target_arch = "x86_64")]
        KernelPath::Avx2Fma | KernelPath::Avx512 if KernelPath::Avx2Fma.is_available() => unsafe {
            rmsprop_polyak_fma(p, g, v, t, c)
        },
        _ => rmsprop_polyak_loop(p, g, v, t, c),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn rmsprop_polyak_fma(
    p: &mut [f32],
    g: &[f32],
    v: &mut [f32],
    t: Option<&mut [f32]>,
    c: RmsPropScalars,
) {
    rmsprop_polyak_loop(p, g, v, t, c)
}

#[inline(always)]
fn rmsprop_polyak_loop(
    p: &mut [f32],
    g: &[f32],
    v: &mut [f32],
    t: Option<&mut [f32]>,
    c: RmsPropScalars,
) {
    let step = |p: &mut f32, g: f32, v: &mut f32| {
        *v = (c.one_minus_alpha * g).mul_add(g, c.alpha * *v);
        *p += (c.neg_lr * g) / (v.sqrt() + c.eps);
    };
    match (t, c.tau) {
        (Some(t), Some(tau)) => {
            for (((p, &g), v), t) in p.iter_mut().zip(g).zip(v.iter_mut()).zip(t.iter_mut()) {
                step(p, g, v);
                *t = tau.mul_add(*p - *t, *t);
            }
        }
        _ => {
            for ((p, &g), v) in p.iter_mut().zip(g).zip(v.iter_mut()) {
                step(p, g, v);
            }
        }
    }
}

/// The bytes of a contiguous f32 CPU tensor, checked: (address, length in elements).
fn f32_extent(t: &tch::Tensor, what: &str) -> (usize, usize) {
    assert!(t.defined(), "fused step: {what} is undefined");
    assert_eq!(t.kind(), tch::Kind::Float, "fused step: {what} must be f32");
    assert_eq!(
        t.device(),
        tch::Device::Cpu,
        "fused step: {what} must be on the CPU"
    );
    let (size, stride) = (t.size(), t.stride());
    let mut expected = 1i64;
    for (&n, &s) in size.iter().zip(&stride).rev() {
        assert!(
            n == 1 || s == expected,
            "fused step: {what} must be contiguous"
        );
        expected *= n;
    }
    let len = t.numel();
    (t.data_ptr() as usize, len)
}

/// [`rmsprop_polyak_slices`] on tensors: parameter `p`, gradient `g`, RMSprop state `v` and
/// the Polyak target `t`, each a contiguous f32 CPU tensor of the same length, no two
/// sharing memory (all checked; panics otherwise).
pub(crate) fn rmsprop_polyak(
    path: KernelPath,
    p: &tch::Tensor,
    g: &tch::Tensor,
    v: &tch::Tensor,
    t: Option<&tch::Tensor>,
    c: RmsPropScalars,
) {
    let mut extents = vec![
        f32_extent(p, "parameter"),
        f32_extent(g, "gradient"),
        f32_extent(v, "state"),
    ];
    if let Some(t) = t {
        extents.push(f32_extent(t, "target"));
    }
    let len = extents[0].1;
    assert!(
        extents.iter().all(|&(_, n)| n == len),
        "fused step: parameter, gradient, state and target lengths differ"
    );
    if len == 0 {
        return;
    }
    for (i, &(a, _)) in extents.iter().enumerate() {
        for &(b, _) in &extents[i + 1..] {
            let bytes = 4 * len;
            assert!(
                a + bytes <= b || b + bytes <= a,
                "fused step: two of its tensors share memory"
            );
        }
    }
    let at = |i: usize| extents[i].0 as *mut f32;
    // SAFETY: each pointer is the first element of a live, contiguous f32 CPU tensor of `len`
    // elements (checked above) that the borrowed handles keep allocated for this call; the
    // four ranges are disjoint (checked), so the slices do not alias one another; no other
    // code runs while they exist (the loop is plain arithmetic, LibTorch ops on CPU are
    // synchronous and nothing else touches the learner's tensors during its update).
    let (ps, gs, vs) = unsafe {
        (
            std::slice::from_raw_parts_mut(at(0), len),
            std::slice::from_raw_parts(at(1) as *const f32, len),
            std::slice::from_raw_parts_mut(at(2), len),
        )
    };
    // SAFETY: as above, for the fourth range.
    let ts = t.map(|_| unsafe { std::slice::from_raw_parts_mut(at(3), len) });
    rmsprop_polyak_slices(path, ps, gs, vs, ts, c);
}
