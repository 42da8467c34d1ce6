//! tanh over an f32 slice in place, one loop compiled for AVX-512F, for AVX2+FMA and for the
//! baseline, chosen at run time. Every path runs the same IEEE operations (multiply-adds fused
//! through `f32::mul_add` on all of them), so all give the same bits.
//!
//! For |x| < 1, tanh x = x + x^3 P(x^2) with P of degree 6 (a least-squares fit of relative
//! error on [0, 1], below 7e-9 before rounding); above, (1 - e) / (1 + e) with e = e^(-2|x|) =
//! 2^-(2 |x| log2 e) from the degree-6 polynomial of the RBF kernel's exponential, the exponent
//! capped at 40 (tanh is 1 in f32 from |x| = 9.01). The sign is copied back; NaN stays NaN.

use super::{exp2_neg, KernelPath};

/// P's coefficients, lowest degree first.
const ODD: [f32; 7] = [
    -0.333_333,
    0.133_323_83,
    -0.053_881_872,
    0.021_492_014,
    -0.007_953_291,
    0.002_306_193,
    -0.000_359_738_62,
];

const TWO_LOG2_E: f32 = 2.0 * std::f32::consts::LOG2_E;
const MAX_EXPONENT: f32 = 40.0;

#[inline(always)]
fn tanh_one(x: f32) -> f32 {
    let ax = x.abs();
    let s = ax * ax;
    let mut p = ODD[6];
    for &c in ODD[..6].iter().rev() {
        p = p.mul_add(s, c);
    }
    let near = (ax * s).mul_add(p, ax);
    let y = ax * TWO_LOG2_E;
    let y = if y > MAX_EXPONENT { MAX_EXPONENT } else { y };
    let e = exp2_neg(y);
    let far = (1.0 - e) / (1.0 + e);
    let r = if ax < 1.0 { near } else { far };
    r.copysign(x)
}

#[inline(always)]
fn tanh_loop(x: &mut [f32]) {
    for v in x {
        *v = tanh_one(*v);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn tanh_avx512(x: &mut [f32]) {
    tanh_loop(x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn tanh_avx2(x: &mut [f32]) {
    tanh_loop(x)
}

/// tanh of every entry, in place, on `path` (panics if this CPU lacks its features).
pub fn tanh_in_place_on(path: KernelPath, x: &mut [f32]) {
    assert!(
        path.is_available(),
        "tanh: this CPU cannot run the {} path",
        path.name()
    );
    match path {
        KernelPath::Baseline => tanh_loop(x),
        // SAFETY: the CPU has AVX2 and FMA (checked above), the function's only requirement.
        #[cfg(target_arch = "x86_64")]
        KernelPath::Avx2Fma => unsafe { tanh_avx2(x) },
        // SAFETY: as above, for AVX-512F.
        #[cfg(target_arch = "x86_64")]
        KernelPath::Avx512 => unsafe { tanh_avx512(x) },
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("no such path on this architecture"),
    }
}

/// tanh of every entry, in place, on the widest path this CPU has.
pub fn tanh_in_place(x: &mut [f32]) {
    tanh_in_place_on(KernelPath::detect(), x)
}
