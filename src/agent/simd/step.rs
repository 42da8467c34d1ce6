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
pub(super) fn f32_extent(t: &tch::Tensor, what: &str) -> (usize, usize) {
    assert!(t.defined(), "simd: {what} is undefined");
    assert_eq!(t.kind(), tch::Kind::Float, "simd: {what} must be f32");
    assert_eq!(
        t.device(),
        tch::Device::Cpu,
        "simd: {what} must be on the CPU"
    );
    let (size, stride) = (t.size(), t.stride());
    let mut expected = 1i64;
    for (&n, &s) in size.iter().zip(&stride).rev() {
        assert!(n == 1 || s == expected, "simd: {what} must be contiguous");
        expected *= n;
    }
    let len = t.numel();
    (t.data_ptr() as usize, len)
}

/// `f` on slices over the ranges of contiguous f32 CPU tensors ([`f32_extent`]s): `reads`
/// shared, `writes` exclusive. A written range that overlaps any other panics with `overlap`.
pub(super) fn with_extents<R>(
    reads: &[(usize, usize)],
    writes: &[(usize, usize)],
    overlap: &str,
    f: impl FnOnce(&[&[f32]], &mut [&mut [f32]]) -> R,
) -> R {
    let apart = |(a, n): (usize, usize), (b, m): (usize, usize)| a + 4 * n <= b || b + 4 * m <= a;
    for (i, &x) in writes.iter().enumerate() {
        assert!(
            writes[i + 1..].iter().chain(reads).all(|&y| apart(x, y)),
            "{overlap}"
        );
    }
    // Each range below is the elements of a live, contiguous f32 CPU tensor (the caller's
    // `f32_extent`) that its borrowed handle keeps allocated for this call; written ranges
    // overlap nothing else (checked); nothing else touches them while the slices exist
    // (LibTorch's CPU ops are synchronous and the callers are single-threaded). An empty
    // tensor's data pointer may be null: its slice is the empty one.
    let shared: Vec<&[f32]> = reads
        .iter()
        .map(|&(a, n)| match n {
            0 => &[][..],
            // SAFETY: as said above, for a non-empty tensor.
            _ => unsafe { std::slice::from_raw_parts(a as *const f32, n) },
        })
        .collect();
    let mut exclusive: Vec<&mut [f32]> = writes
        .iter()
        .map(|&(a, n)| match n {
            0 => &mut [][..],
            // SAFETY: as said above, for a non-empty tensor.
            _ => unsafe { std::slice::from_raw_parts_mut(a as *mut f32, n) },
        })
        .collect();
    f(&shared, &mut exclusive)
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
    let parameter = f32_extent(p, "parameter");
    let gradient = f32_extent(g, "gradient");
    let mut writes = vec![parameter, f32_extent(v, "state")];
    if let Some(t) = t {
        writes.push(f32_extent(t, "target"));
    }
    let len = gradient.1;
    assert!(
        writes.iter().all(|&(_, n)| n == len),
        "fused step: parameter, gradient, state and target lengths differ"
    );
    if len == 0 {
        return;
    }
    let overlap = "fused step: two of its tensors share memory";
    with_extents(&[gradient], &writes, overlap, |r, w| match w {
        [ps, vs, ts] => rmsprop_polyak_slices(path, ps, r[0], vs, Some(ts), c),
        [ps, vs] => rmsprop_polyak_slices(path, ps, r[0], vs, None, c),
        _ => unreachable!("two or three written tensors"),
    });
}

/// The scalars of one Adam step over flat parameters (`optim::Adam::over_flat`), each rounded
/// to f32 as LibTorch rounds them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AdamScalars {
    pub beta1: f32,
    pub one_minus_beta1: f32,
    pub beta2: f32,
    pub one_minus_beta2: f32,
    pub eps: f32,
    pub step_size: f32,
    pub bias2_sqrt: f32,
}

impl AdamScalars {
    /// Adam's constants in f32, from the f64 betas, epsilon, step size lr / (1 - b1^t) and
    /// sqrt(1 - b2^t).
    pub(crate) fn new(b1: f64, b2: f64, eps: f64, step_size: f64, bias2_sqrt: f64) -> Self {
        AdamScalars {
            beta1: b1 as f32,
            one_minus_beta1: (1.0 - b1) as f32,
            beta2: b2 as f32,
            one_minus_beta2: (1.0 - b2) as f32,
            eps: eps as f32,
            step_size: step_size as f32,
            bias2_sqrt: bias2_sqrt as f32,
        }
    }
}

/// Adam's per-tensor operations as one pass, in separate roundings (no fused multiply-adds,
/// so every vector width gives the same bits):
/// m <- b1 m + (1 - b1) g; v <- b2 v + ((1 - b2) g) g;
/// p <- p - step_size (m / (sqrt(v) / sqrt(1 - b2^t) + eps)).
#[inline(always)]
fn adam_loop(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: AdamScalars) {
    for (((p, m), v), &g) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
        *m = *m * c.beta1 + g * c.one_minus_beta1;
        *v = *v * c.beta2 + (g * c.one_minus_beta2) * g;
        *p -= *m / (v.sqrt() / c.bias2_sqrt + c.eps) * c.step_size;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn adam_avx2(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: AdamScalars) {
    adam_loop(p, g, m, v, c)
}

/// [`adam_loop`] on slices, vectorised for AVX2 where the CPU has it (the same bits).
pub(crate) fn adam_slices(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: AdamScalars) {
    assert!(g.len() == p.len() && m.len() == p.len() && v.len() == p.len());
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked), the function's only requirement.
        unsafe { adam_avx2(p, g, m, v, c) };
        return;
    }
    adam_loop(p, g, m, v, c)
}

/// One Adam step in place on the flat parameter tensor `flat` (contiguous f32 CPU) from
/// `grads`, contiguous f32 CPU tensors that tile it in order and share no memory with it;
/// `m` and `v` are the flat state (checked; panics otherwise).
pub(crate) fn adam_flat(
    flat: &tch::Tensor,
    grads: &[tch::Tensor],
    m: &mut [f32],
    v: &mut [f32],
    c: AdamScalars,
) {
    let (p_at, len) = f32_extent(flat, "parameter");
    assert!(
        m.len() == len && v.len() == len,
        "adam: state of the wrong size"
    );
    let extents: Vec<(usize, usize)> = grads.iter().map(|g| f32_extent(g, "gradient")).collect();
    assert_eq!(
        extents.iter().map(|e| e.1).sum::<usize>(),
        len,
        "adam: gradients of the wrong sizes"
    );
    for &(g_at, n) in &extents {
        assert!(
            n == 0 || g_at + 4 * n <= p_at || p_at + 4 * len <= g_at,
            "adam: a gradient shares memory with the parameters"
        );
    }
    if len == 0 {
        return;
    }
    // SAFETY: `p_at` is the first element of a live, contiguous f32 CPU tensor of `len`
    // elements (checked) that `flat` keeps allocated for this call; no gradient overlaps it
    // (checked) and nothing else reads or writes it while the slice exists (LibTorch ops on
    // CPU are synchronous and the learner's update is single-threaded).
    let ps = unsafe { std::slice::from_raw_parts_mut(p_at as *mut f32, len) };
    let mut offset = 0;
    for &(g_at, n) in &extents {
        if n == 0 {
            continue;
        }
        // SAFETY: as above: a live contiguous f32 tensor of `n` elements, only read here and
        // disjoint from the parameters.
        let gs = unsafe { std::slice::from_raw_parts(g_at as *const f32, n) };
        let r = offset..offset + n;
        adam_slices(&mut ps[r.clone()], gs, &mut m[r.clone()], &mut v[r], c);
        offset += n;
    }
}

/// The scalars of one per-tensor Adam or AdamW step (`optim::Adam`, `optim::AdamW`), each
/// rounded to f32 as LibTorch rounds them; `keep` = 1 - lr wd for AdamW's decay.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AdamTensorScalars {
    pub adam: AdamScalars,
    pub keep: Option<f32>,
}

/// LibTorch's per-tensor Adam operations (`p.mul_(keep)` for AdamW; `m.mul_(b1).add_(g * (1 -
/// b1))`; `v.mul_(b2).addcmul_(g * (1 - b2), g)`; `p.sub_(m / (v.sqrt() / sqrt(1 - b2^t) +
/// eps) * step_size)`) as one pass with their roundings: only `addcmul_`'s multiply-add is
/// fused, as Debian's LibTorch fuses it (see `rbf_dqn::fused`).
#[inline(always)]
fn adam_tensor_loop(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: AdamTensorScalars) {
    let a = c.adam;
    for (((p, m), v), &g) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
        if let Some(keep) = c.keep {
            *p *= keep;
        }
        *m = *m * a.beta1 + g * a.one_minus_beta1;
        *v = (g * a.one_minus_beta2).mul_add(g, *v * a.beta2);
        *p -= *m / (v.sqrt() / a.bias2_sqrt + a.eps) * a.step_size;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn adam_tensor_fma(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: AdamTensorScalars) {
    adam_tensor_loop(p, g, m, v, c)
}

/// `f` on the elements of each of `tensors`, contiguous f32 CPU tensors that share no memory
/// (checked; panics otherwise), as mutable slices: to fill reused tensors without temporaries.
/// Nothing else may touch the tensors while `f` runs.
pub(crate) fn with_f32_mut<R>(
    tensors: &[&tch::Tensor],
    f: impl FnOnce(&mut [&mut [f32]]) -> R,
) -> R {
    with_f32(&[], tensors, |_, w| f(w))
}

/// `f` on the elements of `reads` as shared slices and of `writes` as mutable ones, each a
/// contiguous f32 CPU tensor (checked); a written tensor that shares memory with any other
/// panics. Nothing else may touch the tensors while `f` runs.
pub(crate) fn with_f32<R>(
    reads: &[&tch::Tensor],
    writes: &[&tch::Tensor],
    f: impl FnOnce(&[&[f32]], &mut [&mut [f32]]) -> R,
) -> R {
    let shared: Vec<(usize, usize)> = reads.iter().map(|t| f32_extent(t, "input")).collect();
    let exclusive: Vec<(usize, usize)> = writes.iter().map(|t| f32_extent(t, "output")).collect();
    with_extents(
        &shared,
        &exclusive,
        "simd: a written tensor shares memory with another",
        f,
    )
}

/// Whether `t` is a contiguous f32 CPU tensor (what [`adam_tensor`] takes).
pub(crate) fn is_plain_f32(t: &tch::Tensor) -> bool {
    if !(t.defined() && t.kind() == tch::Kind::Float && t.device() == tch::Device::Cpu) {
        return false;
    }
    let mut expected = 1i64;
    for (&n, &s) in t.size().iter().zip(&t.stride()).rev() {
        if n != 1 && s != expected {
            return false;
        }
        expected *= n;
    }
    true
}

/// One per-tensor Adam (or AdamW) step in one pass over parameter `p`, gradient `g` and the
/// moments `m`, `v`: contiguous f32 CPU tensors of one length, no two sharing memory (checked;
/// panics otherwise). The bits of LibTorch's operations on every path (fma is exact).
pub(crate) fn adam_tensor(
    p: &tch::Tensor,
    g: &tch::Tensor,
    m: &tch::Tensor,
    v: &tch::Tensor,
    c: AdamTensorScalars,
) {
    let parameter = f32_extent(p, "parameter");
    let gradient = f32_extent(g, "gradient");
    let writes = [
        parameter,
        f32_extent(m, "first moment"),
        f32_extent(v, "second moment"),
    ];
    let len = gradient.1;
    assert!(
        writes.iter().all(|&(_, n)| n == len),
        "adam: parameter, gradient and moment lengths differ"
    );
    if len == 0 {
        return;
    }
    let overlap = "adam: two of its tensors share memory";
    with_extents(&[gradient], &writes, overlap, |r, w| {
        let [ps, ms, vs] = w else {
            unreachable!("three written tensors")
        };
        #[cfg(target_arch = "x86_64")]
        if KernelPath::Avx2Fma.is_available() {
            // SAFETY: the CPU has AVX2 and FMA (checked), the function's only requirement.
            unsafe { adam_tensor_fma(ps, r[0], ms, vs, c) };
            return;
        }
        adam_tensor_loop(ps, r[0], ms, vs, c)
    })
}

/// The Polyak update t <- fma(tau, s - t, t) over slices: the bits of LibTorch's
/// `target.lerp_(source, tau)` for tau < 1/2 on CPUs with AVX2+FMA (see `rbf_dqn::fused`).
#[inline(always)]
fn polyak_loop(t: &mut [f32], s: &[f32], tau: f32) {
    for (t, &s) in t.iter_mut().zip(s) {
        *t = tau.mul_add(s - *t, *t);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn polyak_fma(t: &mut [f32], s: &[f32], tau: f32) {
    polyak_loop(t, s, tau)
}

/// [`polyak_loop`] on contiguous f32 CPU tensors of one length that share no memory (checked;
/// panics otherwise). Returns false, changing nothing, where the CPU lacks AVX2+FMA (LibTorch
/// does not fuse there) or |tau| >= 1/2 (`lerp_` takes another formula): the caller runs
/// `lerp_`. (The bits are those of LibTorch's AVX2 and AVX-512 kernels, which it picks on such
/// CPUs unless `ATEN_CPU_CAPABILITY` forces its default ones.)
pub(crate) fn polyak(target: &tch::Tensor, source: &tch::Tensor, tau: f32) -> bool {
    if !(tau.abs() < 0.5 && KernelPath::Avx2Fma.is_available()) {
        return false;
    }
    let written = f32_extent(target, "target");
    let read = f32_extent(source, "source");
    assert_eq!(
        written.1, read.1,
        "polyak: target and source lengths differ"
    );
    if written.1 > 0 {
        let overlap = "polyak: target and source share memory";
        with_extents(&[read], &[written], overlap, |r, w| {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU has AVX2 and FMA (checked above), the function's only requirement.
            unsafe {
                polyak_fma(w[0], r[0], tau)
            };
            #[cfg(not(target_arch = "x86_64"))]
            polyak_loop(w[0], r[0], tau);
        });
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    fn draw(rng: &mut crate::rng::Rng, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(lo..hi)).collect()
    }

    const C: AdamScalars = AdamScalars {
        beta1: 0.9,
        one_minus_beta1: 0.1,
        beta2: 0.999,
        one_minus_beta2: 0.001,
        eps: 1e-8,
        step_size: 1e-3,
        bias2_sqrt: 0.0447,
    };

    /// The vectorised Adam pass, on tensors, has the bits of one scalar element at a time.
    #[test]
    fn flat_adam_has_the_bits_of_the_scalar_formula() {
        let mut rng = crate::rng::stream(3, "adam-step-test", 0);
        let n = 1003;
        let (p0, g) = (draw(&mut rng, n, -1.0, 1.0), draw(&mut rng, n, -2.0, 2.0));
        let (m0, v0) = (draw(&mut rng, n, -0.1, 0.1), draw(&mut rng, n, 0.0, 0.01));
        let (mut p, mut m, mut v) = (p0.clone(), m0.clone(), v0.clone());
        for i in 0..n {
            let mut one = [p[i]];
            adam_loop(&mut one, &g[i..=i], &mut m[i..=i], &mut v[i..=i], C);
            p[i] = one[0];
        }
        let flat = tch::Tensor::of_slice(&p0);
        let grads = [
            tch::Tensor::of_slice(&g[..400]).reshape(&[20, 20]),
            tch::Tensor::of_slice(&g[400..]),
        ];
        let (mut tm, mut tv) = (m0, v0);
        adam_flat(&flat, &grads, &mut tm, &mut tv, C);
        let mut got = vec![0f32; flat.numel()];
        flat.copy_data(&mut got, flat.numel());
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_ne!(bits(&got), bits(&p0));
        assert_eq!(bits(&got), bits(&p));
        assert_eq!(bits(&tm), bits(&m));
        assert_eq!(bits(&tv), bits(&v));
    }

    /// The Polyak pass has `lerp_`'s bits, on a length that leaves a vector remainder.
    #[test]
    fn polyak_has_the_bits_of_lerp() {
        let mut rng = crate::rng::stream(4, "polyak-test", 0);
        let n = 1003;
        let (t0, s) = (draw(&mut rng, n, -1.0, 1.0), draw(&mut rng, n, -1.0, 1.0));
        let source = tch::Tensor::of_slice(&s);
        let (ours, theirs) = (tch::Tensor::of_slice(&t0), tch::Tensor::of_slice(&t0));
        if !polyak(&ours, &source, 0.005) {
            eprintln!("skipped: no AVX2+FMA, the update is lerp_ itself");
            return;
        }
        let _ = theirs.shallow_clone().lerp_(&source, 0.005);
        let bits = |t: &tch::Tensor| {
            let mut v = vec![0f32; n];
            t.copy_data(&mut v, n);
            v.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        };
        assert_ne!(
            bits(&ours),
            t0.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(bits(&ours), bits(&theirs));
        assert!(!polyak(&ours, &source, 0.5), "tau >= 1/2 is left to lerp_");
        assert!(
            !polyak(&ours, &source, -0.5),
            "tau <= -1/2 is left to lerp_"
        );
        assert!(polyak(&ours, &source, -0.25));
        let _ = theirs.shallow_clone().lerp_(&source, -0.25);
        assert_eq!(
            bits(&ours),
            bits(&theirs),
            "a negative tau below 1/2 in size"
        );
    }
}
