//! The pair loop of the RBF kernel in explicit 16-lane vectors, once per instruction set
//! (AVX-512F, AVX2+FMA, and a portable baseline), chosen at run time. The only `unsafe` outside
//! `src/mujoco/`: the intrinsics and `#[target_feature]` functions, which are sound to call only
//! on a CPU that has the features; [`pairs`] checks them with [`KernelPath::is_available`].
//!
//! Every path runs the same sequence of IEEE operations on the same 16 lanes (lane l of a
//! chunk holds centroid 16c + l): the AVX-512 path as one register, AVX2 as two, the baseline as
//! an array the compiler vectorises as it likes. The paths take rows in groups of different
//! sizes (4 on AVX-512, 2 on AVX2, 1 on the baseline) for independent chains of operations, but
//! every sum gets its terms in the order of one row at a time. Multiply-adds are fused on every
//! path (the baseline through `f32::mul_add`, in software where the CPU has no FMA: slow but
//! exact), so all paths give the same bits.
//!
//! Also, in submodule `step`, the fused RMSprop + Polyak pass of `rbf_dqn::fused` and the flat
//! Adam pass of TD3 and SAC (`optim::Adam::over_flat`), the one place that reads and writes
//! tensor memory as Rust slices (checked shapes, disjoint ranges); in submodule `tanh`, tanh
//! over a slice (RBF-DQN's centroids); in submodule `norm`, LayerNorm and SiLU/ReLU over a
//! hidden layer's rows and their backward pass (the CQN network's).
#![allow(unsafe_code)]

use std::sync::OnceLock;

mod norm;
mod step;
mod tanh;
pub use norm::{
    norm_act_backward, norm_act_backward_on, norm_act_forward, norm_act_forward_on, Activation,
    Norm, NormGrads, NormTape, NormTensors,
};
pub(crate) use step::{
    adam_flat, adam_tensor, is_plain_f32, polyak, rmsprop_polyak, with_f32, with_f32_mut,
    AdamScalars, AdamTensorScalars, RmsPropScalars,
};
pub use tanh::{tanh_in_place, tanh_in_place_on};

/// Centroids per chunk of the pair loop.
pub(super) const CHUNK: usize = 16;

/// Instruction sets the kernel is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KernelPath {
    /// Portable code the compiler vectorises for the binary's target (SSE2 on x86-64).
    Baseline,
    /// AVX2 with FMA.
    Avx2Fma,
    /// AVX-512F.
    Avx512,
}

impl KernelPath {
    /// Every path, narrowest first.
    pub const ALL: [KernelPath; 3] = [
        KernelPath::Baseline,
        KernelPath::Avx2Fma,
        KernelPath::Avx512,
    ];

    /// Whether this CPU can run the path.
    pub fn is_available(self) -> bool {
        match self {
            KernelPath::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2Fma => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The paths this CPU can run, narrowest first.
    pub fn available() -> Vec<KernelPath> {
        Self::ALL.into_iter().filter(|p| p.is_available()).collect()
    }

    /// The widest path this CPU can run (detected once).
    pub fn detect() -> KernelPath {
        static DETECTED: OnceLock<KernelPath> = OnceLock::new();
        *DETECTED.get_or_init(|| {
            *Self::available()
                .last()
                .expect("the baseline path is always available")
        })
    }

    /// Name for logs and recorded versions.
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Baseline => "baseline",
            KernelPath::Avx2Fma => "AVX2+FMA",
            KernelPath::Avx512 => "AVX-512F",
        }
    }
}

/// One state's inputs to the pair loop.
pub(super) struct Rows<'a> {
    /// N x A scaled coordinates, row-major.
    pub scaled: &'a [f32],
    /// The same in chunks of CHUNK centroids, each chunk A rows of CHUNK lanes; padding 0.
    pub coords: &'a [f32],
    /// N values, then zeros to a whole chunk.
    pub values: &'a [f32],
    pub n: usize,
    pub a: usize,
    /// kappa^2 1e-7 (see `rbf_kernel`).
    pub eps: f32,
}

/// The range of the scaled distances (bounded by the caller), which picks the exponential.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum ExpRange {
    /// All in [0, 1/2]: a polynomial of lower degree, no range reduction.
    Small,
    /// All at most 125: no flush to zero needed.
    Normal,
    /// Anything, including NaN.
    Any,
}

/// Adds row i's sums over j >= i to num[i], den[i] and each pair's term to column j > i, for
/// every i (`num`, `den` zeroed, whole chunks long).
pub(super) fn pairs(path: KernelPath, r: &Rows, range: ExpRange, num: &mut [f32], den: &mut [f32]) {
    let padded = r.n.div_ceil(CHUNK) * CHUNK;
    assert!(r.n >= 1 && r.a >= 1, "rbf kernel: need N >= 1 and A >= 1");
    assert!(r.scaled.len() == r.n * r.a && r.coords.len() == padded * r.a);
    assert!(r.values.len() == padded && num.len() == padded && den.len() == padded);
    assert!(
        path.is_available(),
        "rbf kernel: this CPU cannot run the {} path",
        path.name()
    );
    macro_rules! by_a {
        ($m:ident, $small:literal, $flush:literal) => {
            match r.a {
                1 => $m::pairs::<1, $small, $flush>(r, num, den),
                2 => $m::pairs::<2, $small, $flush>(r, num, den),
                3 => $m::pairs::<3, $small, $flush>(r, num, den),
                4 => $m::pairs::<4, $small, $flush>(r, num, den),
                5 => $m::pairs::<5, $small, $flush>(r, num, den),
                6 => $m::pairs::<6, $small, $flush>(r, num, den),
                7 => $m::pairs::<7, $small, $flush>(r, num, den),
                8 => $m::pairs::<8, $small, $flush>(r, num, den),
                _ => $m::pairs::<0, $small, $flush>(r, num, den),
            }
        };
    }
    macro_rules! by_dims {
        ($m:ident) => {
            match range {
                ExpRange::Small => by_a!($m, true, false),
                ExpRange::Normal => by_a!($m, false, false),
                ExpRange::Any => by_a!($m, false, true),
            }
        };
    }
    match path {
        KernelPath::Baseline => by_dims!(baseline),
        // SAFETY: `is_available` checked above that the CPU has AVX2 and FMA, the only
        // requirement of these functions; the shapes they index were asserted above.
        #[cfg(target_arch = "x86_64")]
        KernelPath::Avx2Fma => unsafe { by_dims!(avx2) },
        // SAFETY: as above, for AVX-512F.
        #[cfg(target_arch = "x86_64")]
        KernelPath::Avx512 => unsafe { by_dims!(avx512) },
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("no such path on this architecture"),
    }
}

/// 2^-y for y in [0, 126]: -y = n + f with n = round(-y), the polynomial C in g = -f times 2^n
/// (the RBF kernel's exponential, scalar; shared by `tanh` and `norm`).
#[inline(always)]
fn exp2_neg(y: f32) -> f32 {
    let t = ROUNDER - y;
    let g = y + (t - ROUNDER);
    let g2 = g * g;
    let g4 = g2 * g2;
    let p01 = g2.mul_add(C3.mul_add(g, C2), C1.mul_add(g, 1.0));
    g4.mul_add(C6.mul_add(g2, C5.mul_add(g, C4)), p01)
        * f32::from_bits(t.to_bits().wrapping_sub(EXP_BIAS_OFFSET) << 23)
}

/// MASKS[k][l]: all-ones if l >= k, else zero (k = 0..=CHUNK); or the reverse with `BELOW`.
const fn lane_masks<const BELOW: bool>() -> [[u32; CHUNK]; CHUNK + 1] {
    let mut m = [[0u32; CHUNK]; CHUNK + 1];
    let mut k = 0;
    while k <= CHUNK {
        let mut l = 0;
        while l < CHUNK {
            if (l >= k) != BELOW {
                m[k][l] = u32::MAX;
            }
            l += 1;
        }
        k += 1;
    }
    m
}
static LANES_FROM: [[u32; CHUNK]; CHUNK + 1] = lane_masks::<false>();
static LANES_BELOW: [[u32; CHUNK]; CHUNK + 1] = lane_masks::<true>();

/// Lanes summed in a fixed tree (halves added pairwise).
#[inline(always)]
fn tree_sum(mut x: [f32; CHUNK]) -> f32 {
    let mut width = CHUNK / 2;
    while width > 0 {
        for l in 0..width {
            x[l] += x[l + width];
        }
        width /= 2;
    }
    x[0]
}

// The exponential's constants, shared with `rbf_kernel`'s scalar `exp2_neg_kernel` so every path
// uses the same bits. Adding ROUNDER (1.5 * 2^23) rounds to an integer that then sits in the low
// mantissa bits; EXP_BIAS_OFFSET is its bits minus 127. C1..C6: Taylor coefficients of
// 2^f = e^(f ln 2) with the odd ones negated, as the polynomial is evaluated at g = -f.
pub(super) const ROUNDER: f32 = 12_582_912.0;
const EXP_BIAS_OFFSET: u32 = 0x4B40_0000 - 127;
const LN2: f64 = std::f64::consts::LN_2;
pub(super) const C1: f32 = -(LN2 as f32);
pub(super) const C2: f32 = (LN2 * LN2 / 2.0) as f32;
pub(super) const C3: f32 = -((LN2 * LN2 * LN2 / 6.0) as f32);
pub(super) const C4: f32 = (LN2 * LN2 * LN2 * LN2 / 24.0) as f32;
pub(super) const C5: f32 = -((LN2 * LN2 * LN2 * LN2 * LN2 / 120.0) as f32);
pub(super) const C6: f32 = (LN2 * LN2 * LN2 * LN2 * LN2 * LN2 / 720.0) as f32;
pub(super) const EXP2_MAX_ARG: f32 = 126.0;

/// 2^-x on [0, 1/2] as c0 + c1 x + ... + c4 x^4 (Horner, fused): the Chebyshev interpolant of
/// degree 4 on that interval, relative error below 1.6e-7 (`rbf_kernel`'s tests).
pub(super) const SMALL_EXP2: [f32; 5] = [
    0.99999994,
    -0.6931402,
    0.24011347,
    -0.054860868,
    0.008100001,
];

/// The pair loop over the vector operations of the enclosing module (`V`, `splat`, `load`,
/// `store`, `add`, `sub`, `mul`, `fma`, `sqrt`, `gt_select`, `and_bits`, `exp2_scale`), in functions
/// carrying the module's `#[target_feature]` so that those operations inline.
macro_rules! pair_loop {
    ($rows:literal $(, $feat:meta)?) => {
        use super::*;

        /// Rows per group in the pair loop.
        const ROWS: usize = $rows;

        /// 2^-x per lane, exactly as `rbf_kernel::exp2_neg_kernel::<FLUSH>`, or with `SMALL`
        /// (the caller guarantees 0 <= x <= 1/2) as `rbf_kernel::exp2_neg_small`.
        #[inline]
        $(#[$feat])?
        fn exp2_neg<const SMALL: bool, const FLUSH: bool>(x: V) -> V {
            if SMALL {
                let [s0, s1, s2, s3, s4] = SMALL_EXP2;
                return fma(fma(fma(fma(splat(s4), x, splat(s3)), x, splat(s2)), x, splat(s1)), x, splat(s0));
            }
            let (t, g) = {
                let xc = if FLUSH {
                    gt_select(x, splat(EXP2_MAX_ARG), splat(EXP2_MAX_ARG), x)
                } else {
                    x
                };
                let t = sub(splat(ROUNDER), xc);
                let n = sub(t, splat(ROUNDER));
                (t, add(xc, n))
            };
            let g2 = mul(g, g);
            let g4 = mul(g2, g2);
            let p01 = fma(g2, fma(splat(C3), g, splat(C2)), fma(splat(C1), g, splat(1.0)));
            let p = fma(g4, fma(splat(C6), g2, fma(splat(C5), g, splat(C4))), p01);
            let e = mul(p, exp2_scale(t));
            if FLUSH {
                gt_select(x, splat(EXP2_MAX_ARG), splat(0.0), e)
            } else {
                e
            }
        }

        /// See [`super::pairs`]; `A` is the action dimension, or 0 for `r.a` at run time. Rows
        /// go in groups of `ROWS` (the path's choice; one at the end), whose chains of operations
        /// are independent: the group's rows in order on each chunk give every sum the order of
        /// one row at a time, so the bits do not depend on `ROWS`.
        $(#[$feat])?
        pub(super) fn pairs<const A: usize, const SMALL: bool, const FLUSH: bool>(
            r: &Rows,
            num: &mut [f32],
            den: &mut [f32],
        ) {
            const { assert!(ROWS == 1 || ROWS == 2 || ROWS == 4) };
            let mut i = 0;
            while i + ROWS <= r.n {
                row_group::<A, SMALL, FLUSH, ROWS>(r, i, num, den);
                i += ROWS;
            }
            while i < r.n {
                row_group::<A, SMALL, FLUSH, 1>(r, i, num, den);
                i += 1;
            }
        }

        /// Rows i0..i0 + R (all in one chunk: R divides CHUNK and i0): each row's sums over
        /// j >= i added to num[i], den[i], and its terms to the columns j > i.
        #[inline]
        $(#[$feat])?
        fn row_group<const A: usize, const SMALL: bool, const FLUSH: bool, const R: usize>(
            r: &Rows,
            i0: usize,
            num: &mut [f32],
            den: &mut [f32],
        ) {
            let a = if A > 0 { A } else { r.a };
            let n = r.n;
            let chunks = n.div_ceil(CHUNK);
            let eps = splat(r.eps);
            // The last chunk's lanes past N hold padding: out of row sums (their columns
            // are never read).
            let tail = &LANES_BELOW[n - (chunks - 1) * CHUNK];
            let first = i0 / CHUNK;
            let vi: [V; R] = std::array::from_fn(|k| splat(r.values[i0 + k]));
            let mut acc_num = [splat(0.0); R];
            let mut acc_den = [splat(0.0); R];
            for c in first..chunks {
                let block = &r.coords[c * a * CHUNK..][..a * CHUNK];
                let v = load(&r.values[c * CHUNK..]);
                let mut t = load(&num[c * CHUNK..]);
                let mut d = load(&den[c * CHUNK..]);
                // One row's terms; written out per row (not a loop) so that the accumulators
                // stay in registers.
                macro_rules! row {
                    ($k:expr) => {{
                        let i = i0 + $k;
                        let ci = &r.scaled[i * a..][..a];
                        let mut d2 = eps;
                        for q in 0..a {
                            let dx = sub(load(&block[q * CHUNK..]), splat(ci[q]));
                            d2 = fma(dx, dx, d2);
                        }
                        let mut e = exp2_neg::<SMALL, FLUSH>(sqrt(d2));
                        let mut e_col = e;
                        if c == first {
                            // Row i counts j >= i (the diagonal once), columns j > i.
                            let lane = i % CHUNK;
                            e_col = and_bits(e, &LANES_FROM[lane + 1]);
                            e = and_bits(e, &LANES_FROM[lane]);
                        }
                        if c + 1 == chunks {
                            e = and_bits(e, tail);
                        }
                        t = fma(e_col, vi[$k], t);
                        d = add(d, e_col);
                        acc_num[$k] = fma(e, v, acc_num[$k]);
                        acc_den[$k] = add(acc_den[$k], e);
                    }};
                }
                row!(0);
                if R >= 2 {
                    row!(1 % R);
                }
                if R >= 4 {
                    row!(2 % R);
                    row!(3 % R);
                }
                store(&mut num[c * CHUNK..], t);
                store(&mut den[c * CHUNK..], d);
            }
            let mut lanes = [0f32; CHUNK];
            for k in 0..R {
                store(&mut lanes, acc_num[k]);
                num[i0 + k] += tree_sum(lanes);
                store(&mut lanes, acc_den[k]);
                den[i0 + k] += tree_sum(lanes);
            }
        }
    };
}

/// 16 lanes as a plain array: portable, for any target.
mod baseline {
    type V = [f32; CHUNK];

    #[inline(always)]
    fn map(x: V, f: impl Fn(f32) -> f32) -> V {
        std::array::from_fn(|l| f(x[l]))
    }
    #[inline(always)]
    fn zip(x: V, y: V, f: impl Fn(f32, f32) -> f32) -> V {
        std::array::from_fn(|l| f(x[l], y[l]))
    }
    #[inline(always)]
    fn splat(x: f32) -> V {
        [x; CHUNK]
    }
    #[inline(always)]
    fn load(s: &[f32]) -> V {
        s[..CHUNK].try_into().unwrap()
    }
    #[inline(always)]
    fn store(s: &mut [f32], x: V) {
        s[..CHUNK].copy_from_slice(&x)
    }
    #[inline(always)]
    fn add(x: V, y: V) -> V {
        zip(x, y, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(x: V, y: V) -> V {
        zip(x, y, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(x: V, y: V) -> V {
        zip(x, y, |a, b| a * b)
    }
    /// x * y + z with one rounding.
    #[inline(always)]
    fn fma(x: V, y: V, z: V) -> V {
        std::array::from_fn(|l| x[l].mul_add(y[l], z[l]))
    }
    #[inline(always)]
    fn sqrt(x: V) -> V {
        map(x, f32::sqrt)
    }
    /// if x > lim { a } else { b }, per lane (false for NaN).
    #[inline(always)]
    fn gt_select(x: V, lim: V, a: V, b: V) -> V {
        std::array::from_fn(|l| if x[l] > lim[l] { a[l] } else { b[l] })
    }
    #[inline(always)]
    fn and_bits(x: V, m: &[u32; CHUNK]) -> V {
        std::array::from_fn(|l| f32::from_bits(x[l].to_bits() & m[l]))
    }
    /// 2^round(-x) from t = 1.5 * 2^23 - x.
    #[inline(always)]
    fn exp2_scale(t: V) -> V {
        map(t, |t| {
            f32::from_bits(t.to_bits().wrapping_sub(EXP_BIAS_OFFSET) << 23)
        })
    }

    pair_loop!(1);
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;
    type V = [__m256; 2];

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn splat(x: f32) -> V {
        [_mm256_set1_ps(x); 2]
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn load(s: &[f32]) -> V {
        let s = &s[..CHUNK];
        // SAFETY: `s` holds 16 floats; loadu has no alignment requirement.
        unsafe {
            [
                _mm256_loadu_ps(s.as_ptr()),
                _mm256_loadu_ps(s[8..].as_ptr()),
            ]
        }
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn store(s: &mut [f32], x: V) {
        let s = &mut s[..CHUNK];
        // SAFETY: `s` holds 16 floats; storeu has no alignment requirement.
        unsafe {
            _mm256_storeu_ps(s.as_mut_ptr(), x[0]);
            _mm256_storeu_ps(s[8..].as_mut_ptr(), x[1]);
        }
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn add(x: V, y: V) -> V {
        [_mm256_add_ps(x[0], y[0]), _mm256_add_ps(x[1], y[1])]
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn sub(x: V, y: V) -> V {
        [_mm256_sub_ps(x[0], y[0]), _mm256_sub_ps(x[1], y[1])]
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn mul(x: V, y: V) -> V {
        [_mm256_mul_ps(x[0], y[0]), _mm256_mul_ps(x[1], y[1])]
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn fma(x: V, y: V, z: V) -> V {
        [
            _mm256_fmadd_ps(x[0], y[0], z[0]),
            _mm256_fmadd_ps(x[1], y[1], z[1]),
        ]
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn sqrt(x: V) -> V {
        [_mm256_sqrt_ps(x[0]), _mm256_sqrt_ps(x[1])]
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn gt_select(x: V, lim: V, a: V, b: V) -> V {
        std::array::from_fn(|h| {
            let m = _mm256_cmp_ps::<_CMP_GT_OQ>(x[h], lim[h]);
            _mm256_blendv_ps(b[h], a[h], m)
        })
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn and_bits(x: V, m: &[u32; CHUNK]) -> V {
        // SAFETY: `m` holds 16 u32; loadu has no alignment requirement.
        let (m0, m1) = unsafe {
            (
                _mm256_loadu_si256(m.as_ptr().cast()),
                _mm256_loadu_si256(m[8..].as_ptr().cast()),
            )
        };
        [
            _mm256_and_ps(x[0], _mm256_castsi256_ps(m0)),
            _mm256_and_ps(x[1], _mm256_castsi256_ps(m1)),
        ]
    }
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn exp2_scale(t: V) -> V {
        let off = _mm256_set1_epi32(EXP_BIAS_OFFSET as i32);
        std::array::from_fn(|h| {
            let bits = _mm256_sub_epi32(_mm256_castps_si256(t[h]), off);
            _mm256_castsi256_ps(_mm256_slli_epi32::<23>(bits))
        })
    }

    pair_loop!(2, target_feature(enable = "avx2,fma"));
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;
    type V = __m512;

    #[inline]
    #[target_feature(enable = "avx512f")]
    fn splat(x: f32) -> V {
        _mm512_set1_ps(x)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn load(s: &[f32]) -> V {
        let s = &s[..CHUNK];
        // SAFETY: `s` holds 16 floats; loadu has no alignment requirement.
        unsafe { _mm512_loadu_ps(s.as_ptr()) }
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn store(s: &mut [f32], x: V) {
        let s = &mut s[..CHUNK];
        // SAFETY: `s` holds 16 floats; storeu has no alignment requirement.
        unsafe { _mm512_storeu_ps(s.as_mut_ptr(), x) }
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn add(x: V, y: V) -> V {
        _mm512_add_ps(x, y)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn sub(x: V, y: V) -> V {
        _mm512_sub_ps(x, y)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn mul(x: V, y: V) -> V {
        _mm512_mul_ps(x, y)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn fma(x: V, y: V, z: V) -> V {
        _mm512_fmadd_ps(x, y, z)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn sqrt(x: V) -> V {
        _mm512_sqrt_ps(x)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn gt_select(x: V, lim: V, a: V, b: V) -> V {
        let m = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(x, lim);
        _mm512_mask_blend_ps(m, b, a)
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn and_bits(x: V, m: &[u32; CHUNK]) -> V {
        // SAFETY: `m` holds 16 u32; loadu has no alignment requirement.
        let m = unsafe { _mm512_loadu_si512(m.as_ptr().cast()) };
        _mm512_castsi512_ps(_mm512_and_si512(_mm512_castps_si512(x), m))
    }
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn exp2_scale(t: V) -> V {
        let bits = _mm512_sub_epi32(
            _mm512_castps_si512(t),
            _mm512_set1_epi32(EXP_BIAS_OFFSET as i32),
        );
        _mm512_castsi512_ps(_mm512_slli_epi32::<23>(bits))
    }

    pair_loop!(4, target_feature(enable = "avx512f"));
}
