//! LayerNorm (optional) and an activation (SiLU or ReLU) over the rows of a hidden layer, with
//! the backward pass: one loop compiled for AVX-512F, for AVX2+FMA and for the baseline, chosen
//! at run time. Row sums run over CHUNK lanes added in a fixed tree, the multiply-adds written
//! as `f32::mul_add` are fused on every path and Rust fuses no others, so all paths give the
//! same bits.
//!
//! Forward, row by row: mean and biased variance (two passes), rstd = 1 / sqrt(var + eps),
//! xhat = (z - mean) rstd, y = gamma xhat + beta, a = act(y). Without LayerNorm y = z.
//! SiLU is y s with s = 1 / (1 + e^-y), e^-|y| from the RBF kernel's polynomial 2^x (exponent
//! capped at 126: s is then 1 or e / (1 + e), never overflowing).

use super::step::with_f32;
use super::{exp2_neg, tree_sum, KernelPath, CHUNK};
use tch::Tensor;

/// The activation after the (optional) LayerNorm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Silu,
    Relu,
}

/// LayerNorm's affine parameters and epsilon.
#[derive(Debug, Clone, Copy)]
pub struct Norm<'a> {
    pub gamma: &'a [f32],
    pub beta: &'a [f32],
    pub eps: f32,
}

/// What the backward pass needs from a LayerNorm forward pass: xhat (rows x width) and each
/// row's rstd.
pub struct NormTape<'a> {
    pub xhat: &'a mut [f32],
    pub rstd: &'a mut [f32],
}

const LOG2_E: f32 = std::f32::consts::LOG2_E;
const MAX_EXPONENT: f32 = 126.0;

/// The logistic function, without overflow for any input (NaN stays NaN).
#[inline(always)]
fn sigmoid(y: f32) -> f32 {
    let x = y.abs() * LOG2_E;
    let x = if x > MAX_EXPONENT { MAX_EXPONENT } else { x };
    let e = exp2_neg(x);
    let s = 1.0 / (1.0 + e);
    if y >= 0.0 {
        s
    } else if y < 0.0 {
        e * s
    } else {
        y
    }
}

#[inline(always)]
fn activate(act: Activation, y: f32) -> f32 {
    match act {
        Activation::Silu => y * sigmoid(y),
        // NaN stays NaN, as LibTorch's relu.
        Activation::Relu => {
            if y > 0.0 || y.is_nan() {
                y
            } else {
                0.0
            }
        }
    }
}

/// d act / d y (ReLU's is 0 at 0, as LibTorch's).
#[inline(always)]
fn slope(act: Activation, y: f32) -> f32 {
    match act {
        Activation::Silu => {
            let s = sigmoid(y);
            s * y.mul_add(1.0 - s, 1.0)
        }
        Activation::Relu => {
            if y > 0.0 {
                1.0
            } else {
                0.0
            }
        }
    }
}

/// The sum of f(x_j, y_j) over j, in CHUNK lanes (lane l takes j = l mod CHUNK) added in a
/// fixed tree.
#[inline(always)]
fn lane_sum(x: &[f32], y: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [0f32; CHUNK];
    let (xs, ys) = (x.chunks_exact(CHUNK), y.chunks_exact(CHUNK));
    let (xt, yt) = (xs.remainder(), ys.remainder());
    for (xc, yc) in xs.zip(ys) {
        for ((a, &u), &v) in acc.iter_mut().zip(xc).zip(yc) {
            *a += f(u, v);
        }
    }
    for ((a, &u), &v) in acc.iter_mut().zip(xt).zip(yt) {
        *a += f(u, v);
    }
    tree_sum(acc)
}

#[inline(always)]
fn forward_loop(
    width: usize,
    z: &[f32],
    norm: Option<Norm>,
    act: Activation,
    a: &mut [f32],
    tape: Option<NormTape>,
) {
    let Some(n) = norm else {
        for (o, &y) in a.iter_mut().zip(z) {
            *o = activate(act, y);
        }
        return;
    };
    let inv_width = 1.0 / width as f32;
    let (mut xhat, mut rstds) = match tape {
        Some(t) => (
            Some(t.xhat.chunks_exact_mut(width)),
            Some(t.rstd.iter_mut()),
        ),
        None => (None, None),
    };
    for (zr, ar) in z.chunks_exact(width).zip(a.chunks_exact_mut(width)) {
        let mean = lane_sum(zr, zr, |u, _| u) * inv_width;
        let var = lane_sum(zr, zr, |u, _| (u - mean) * (u - mean)) * inv_width;
        let rstd = 1.0 / (var + n.eps).sqrt();
        let rows = zr.iter().zip(ar.iter_mut()).zip(n.gamma).zip(n.beta);
        match (
            xhat.as_mut().and_then(Iterator::next),
            rstds.as_mut().and_then(Iterator::next),
        ) {
            (Some(xr), Some(r)) => {
                *r = rstd;
                for ((((&u, o), &g), &b), x) in rows.zip(xr.iter_mut()) {
                    let xh = (u - mean) * rstd;
                    *x = xh;
                    *o = activate(act, g.mul_add(xh, b));
                }
            }
            _ => {
                for (((&u, o), &g), &b) in rows {
                    *o = activate(act, g.mul_add((u - mean) * rstd, b));
                }
            }
        }
    }
}

/// The gradients of a backward pass with LayerNorm: (xhat, rstd) from the forward pass's tape,
/// and d gamma, d beta to write (overwritten).
pub struct NormGrads<'a> {
    pub xhat: &'a [f32],
    pub rstd: &'a [f32],
    pub d_gamma: &'a mut [f32],
    pub d_beta: &'a mut [f32],
}

#[inline(always)]
fn backward_loop(
    width: usize,
    da: &[f32],
    z: &[f32],
    norm: Option<(Norm, &mut NormGrads)>,
    act: Activation,
    dz: &mut [f32],
) {
    let Some((n, g)) = norm else {
        for ((d, &y), &up) in dz.iter_mut().zip(z).zip(da) {
            *d = up * slope(act, y);
        }
        return;
    };
    g.d_gamma.fill(0.0);
    g.d_beta.fill(0.0);
    let inv_width = 1.0 / width as f32;
    let rows = da
        .chunks_exact(width)
        .zip(dz.chunks_exact_mut(width))
        .zip(g.xhat.chunks_exact(width))
        .zip(g.rstd);
    for (((dar, dzr), xr), &rstd) in rows {
        // dz holds d xhat = gamma dy until the row's sums are known.
        let cols = dar
            .iter()
            .zip(dzr.iter_mut())
            .zip(xr)
            .zip(n.gamma.iter().zip(n.beta))
            .zip(g.d_gamma.iter_mut().zip(g.d_beta.iter_mut()));
        for ((((&up, d), &x), (&gm, &b)), (dg, db)) in cols {
            let dy = up * slope(act, gm.mul_add(x, b));
            *dg = dy.mul_add(x, *dg);
            *db += dy;
            *d = dy * gm;
        }
        let mean_d = lane_sum(dzr, xr, |d, _| d) * inv_width;
        let mean_dx = lane_sum(dzr, xr, |d, x| d * x) * inv_width;
        for (d, &x) in dzr.iter_mut().zip(xr) {
            *d = rstd * (*d - mean_d - x * mean_dx);
        }
    }
}

/// `$body` compiled with AVX2+FMA (`$avx2`) and with AVX-512F (`$avx512`) enabled.
macro_rules! compiled_for {
    ($body:ident => $avx2:ident, $avx512:ident ($($arg:ident: $ty:ty),*)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2($($arg: $ty),*) {
            $body($($arg),*)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        fn $avx512($($arg: $ty),*) {
            $body($($arg),*)
        }
    };
}

compiled_for!(forward_loop => forward_avx2, forward_avx512(
    w: usize, z: &[f32], n: Option<Norm>, act: Activation, a: &mut [f32], t: Option<NormTape>
));
compiled_for!(backward_loop => backward_avx2, backward_avx512(
    w: usize, da: &[f32], z: &[f32], n: Option<(Norm, &mut NormGrads)>, act: Activation,
    dz: &mut [f32]
));

/// Runs the loop compiled for `path` (baseline | AVX2+FMA | AVX-512F), after checking that
/// this CPU has its features.
macro_rules! on_path {
    ($path:expr, $base:ident | $avx2:ident | $avx512:ident, ($($arg:expr),*)) => {{
        let path: KernelPath = $path;
        assert!(path.is_available(), "norm: this CPU cannot run the {} path", path.name());
        match path {
            KernelPath::Baseline => $base($($arg),*),
            // SAFETY: the CPU has AVX2 and FMA (checked above), the function's only requirement.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2Fma => unsafe { $avx2($($arg),*) },
            // SAFETY: as above, for AVX-512F.
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => unsafe { $avx512($($arg),*) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => unreachable!("no such path on this architecture"),
        }
    }};
}

fn check_rows(width: usize, rows: usize, norm: Option<&Norm>) {
    assert!(width >= 1, "norm: width must be at least 1");
    if let Some(n) = norm {
        assert!(
            n.gamma.len() == width && n.beta.len() == width,
            "norm: gamma and beta need one entry per column"
        );
    }
    assert!(rows < usize::MAX / width, "norm: too many rows");
}

/// a = act(LayerNorm(z)) (or act(z) without `norm`) for rows of `width` on `path`; with a
/// `tape` (LayerNorm only), also xhat and rstd. Panics on mismatched lengths or if this CPU
/// lacks the path's features.
pub fn norm_act_forward_on(
    path: KernelPath,
    width: usize,
    z: &[f32],
    norm: Option<Norm>,
    act: Activation,
    a: &mut [f32],
    tape: Option<NormTape>,
) {
    let rows = z.len() / width.max(1);
    check_rows(width, rows, norm.as_ref());
    assert!(
        z.len() == rows * width && a.len() == z.len(),
        "norm: z and a must be whole rows of one shape"
    );
    if let Some(t) = &tape {
        assert!(norm.is_some(), "norm: a tape records a LayerNorm");
        assert!(
            t.xhat.len() == z.len() && t.rstd.len() == rows,
            "norm: the tape needs xhat per entry and rstd per row"
        );
    }
    on_path!(
        path,
        forward_loop | forward_avx2 | forward_avx512,
        (width, z, norm, act, a, tape)
    );
}

/// dz (and, with LayerNorm, d gamma and d beta) from da, the gradient with respect to the
/// forward pass's output `a`, on `path`. `z` is the forward pass's input (read only without
/// LayerNorm); with it, the tape's xhat and rstd are read instead.
pub fn norm_act_backward_on(
    path: KernelPath,
    width: usize,
    da: &[f32],
    z: &[f32],
    norm: Option<(Norm, &mut NormGrads)>,
    act: Activation,
    dz: &mut [f32],
) {
    let rows = da.len() / width.max(1);
    check_rows(width, rows, norm.as_ref().map(|(n, _)| n));
    assert!(
        da.len() == rows * width && dz.len() == da.len(),
        "norm: da and dz must be whole rows of one shape"
    );
    match &norm {
        Some((_, g)) => assert!(
            g.xhat.len() == da.len()
                && g.rstd.len() == rows
                && g.d_gamma.len() == width
                && g.d_beta.len() == width,
            "norm: xhat, rstd, d gamma and d beta must match the rows"
        ),
        None => assert_eq!(z.len(), da.len(), "norm: z must match da"),
    }
    on_path!(
        path,
        backward_loop | backward_avx2 | backward_avx512,
        (width, da, z, norm, act, dz)
    );
}

/// LayerNorm's tensors for [`norm_act_forward`]: gamma, beta and epsilon.
pub struct NormTensors<'a> {
    pub gamma: &'a Tensor,
    pub beta: &'a Tensor,
    pub eps: f32,
}

/// [`norm_act_forward_on`] on tensors of shape [rows, width] (xhat too; rstd [rows]) on the
/// widest path this CPU has.
pub fn norm_act_forward(
    z: &Tensor,
    norm: Option<&NormTensors>,
    act: Activation,
    a: &Tensor,
    tape: Option<(&Tensor, &Tensor)>,
) {
    let width = *z.size().last().expect("norm: z has a shape") as usize;
    let mut reads = vec![z];
    if let Some(n) = norm {
        reads.extend([n.gamma, n.beta]);
    }
    let mut writes = vec![a];
    if let Some((xhat, rstd)) = tape {
        writes.extend([xhat, rstd]);
    }
    with_f32(&reads, &writes, |r, w| {
        let n = norm.map(|n| Norm {
            gamma: r[1],
            beta: r[2],
            eps: n.eps,
        });
        let (a, rest) = w.split_first_mut().expect("one output");
        let tape = match rest {
            [xhat, rstd] => Some(NormTape { xhat, rstd }),
            _ => None,
        };
        norm_act_forward_on(KernelPath::detect(), width, r[0], n, act, a, tape)
    })
}

/// [`norm_act_backward_on`] on tensors on the widest path this CPU has: with LayerNorm,
/// `norm` and (xhat, rstd, d gamma, d beta).
pub fn norm_act_backward(
    da: &Tensor,
    z: &Tensor,
    norm: Option<(&NormTensors, [&Tensor; 4])>,
    act: Activation,
    dz: &Tensor,
) {
    let width = *da.size().last().expect("norm: da has a shape") as usize;
    let mut reads = vec![da, z];
    let mut writes = vec![dz];
    if let Some((n, [xhat, rstd, dg, db])) = norm {
        reads.extend([n.gamma, n.beta, xhat, rstd]);
        writes.extend([dg, db]);
    }
    with_f32(&reads, &writes, |r, w| {
        let (dz, rest) = w.split_first_mut().expect("one output");
        match (norm, rest) {
            (Some((n, _)), [d_gamma, d_beta]) => {
                let mut g = NormGrads {
                    xhat: r[4],
                    rstd: r[5],
                    d_gamma,
                    d_beta,
                };
                let n = Norm {
                    gamma: r[2],
                    beta: r[3],
                    eps: n.eps,
                };
                norm_act_backward_on(
                    KernelPath::detect(),
                    width,
                    r[0],
                    r[1],
                    Some((n, &mut g)),
                    act,
                    dz,
                )
            }
            _ => norm_act_backward_on(KernelPath::detect(), width, r[0], r[1], None, act, dz),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    /// The forward pass in f64, written from the formulas: a per entry, xhat, rstd per row.
    fn f64_forward(
        width: usize,
        z: &[f32],
        norm: Option<(&[f32], &[f32], f64)>,
        silu: bool,
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let act = |y: f64| {
            if silu {
                y / (1.0 + (-y).exp())
            } else {
                y.max(0.0)
            }
        };
        let (mut a, mut xhat, mut rstd) = (Vec::new(), Vec::new(), Vec::new());
        for row in z.chunks(width) {
            let row: Vec<f64> = row.iter().map(|&v| f64::from(v)).collect();
            let Some((g, b, eps)) = norm else {
                a.extend(row.iter().map(|&y| act(y)));
                continue;
            };
            let mean = row.iter().sum::<f64>() / width as f64;
            let var = row.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / width as f64;
            let r = 1.0 / (var + eps).sqrt();
            rstd.push(r);
            for (j, v) in row.iter().enumerate() {
                let xh = (v - mean) * r;
                xhat.push(xh);
                a.push(act(f64::from(g[j]) * xh + f64::from(b[j])));
            }
        }
        (a, xhat, rstd)
    }

    fn draw(rng: &mut crate::rng::Rng, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(lo..hi)).collect()
    }

    fn assert_near(what: &str, got: &[f32], want: &[f64], tol: f64) {
        assert_eq!(got.len(), want.len(), "{what}: length");
        let scale = want.iter().fold(1e-3f64, |m, w| m.max(w.abs()));
        for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
            let err = (f64::from(g) - w).abs() / scale;
            assert!(err < tol, "{what}[{i}]: {g} against {w}");
        }
    }

    /// Every path matches the f64 formulas, in both directions (the backward against central
    /// differences of the f64 forward pass), and all paths give the same bits.
    #[test]
    fn every_path_matches_the_f64_formulas_with_the_same_bits() {
        let mut rng = crate::rng::stream(5, "norm-test", 0);
        // 37 columns: two whole chunks and a tail; values spanning SiLU's both branches.
        let (rows, width) = (4usize, 37usize);
        let z = draw(&mut rng, rows * width, -9.0, 9.0);
        let gamma = draw(&mut rng, width, 0.5, 1.5);
        let beta = draw(&mut rng, width, -0.5, 0.5);
        let da = draw(&mut rng, rows * width, -1.0, 1.0);
        for (ln, silu) in [(true, true), (true, false), (false, true), (false, false)] {
            let what = format!("layer norm {ln}, silu {silu}");
            let act = if silu {
                Activation::Silu
            } else {
                Activation::Relu
            };
            let norm = ln.then_some(Norm {
                gamma: &gamma,
                beta: &beta,
                eps: 1e-5,
            });
            let f64_norm = ln.then_some((&gamma[..], &beta[..], 1e-5));
            let (want_a, want_xhat, want_rstd) = f64_forward(width, &z, f64_norm, silu);
            // d/dz of sum(da a), d gamma and d beta, by central differences in f64.
            let loss = |z: &[f32], g: &[f32], b: &[f32]| -> f64 {
                let n = ln.then_some((g, b, 1e-5));
                let (a, _, _) = f64_forward(width, z, n, silu);
                a.iter().zip(&da).map(|(a, &d)| a * f64::from(d)).sum()
            };
            let fd = |v: &[f32], k: usize, f: &dyn Fn(&[f32]) -> f64| {
                let h = 1e-3f32;
                let (mut up, mut down) = (v.to_vec(), v.to_vec());
                up[k] += h;
                down[k] -= h;
                (f(&up) - f(&down)) / f64::from(up[k] - down[k])
            };
            let want_dz: Vec<f64> = (0..z.len())
                .map(|k| fd(&z, k, &|v| loss(v, &gamma, &beta)))
                .collect();
            let mut outputs = Vec::new();
            for path in KernelPath::available() {
                let mut a = vec![0f32; z.len()];
                let (mut xhat, mut rstd) = (vec![0f32; z.len()], vec![0f32; rows]);
                let tape = ln.then(|| NormTape {
                    xhat: &mut xhat,
                    rstd: &mut rstd,
                });
                norm_act_forward_on(path, width, &z, norm, act, &mut a, tape);
                assert_near(&format!("{what}: a"), &a, &want_a, 1e-6);
                let mut dz = vec![0f32; z.len()];
                let (mut dg, mut db) = (vec![0f32; width], vec![0f32; width]);
                if ln {
                    assert_near(&format!("{what}: xhat"), &xhat, &want_xhat, 1e-6);
                    assert_near(&format!("{what}: rstd"), &rstd, &want_rstd, 1e-6);
                    let mut grads = NormGrads {
                        xhat: &xhat,
                        rstd: &rstd,
                        d_gamma: &mut dg,
                        d_beta: &mut db,
                    };
                    let n = norm.map(|n| (n, &mut grads));
                    norm_act_backward_on(path, width, &da, &z, n, act, &mut dz);
                    let want_dg: Vec<f64> = (0..width)
                        .map(|k| fd(&gamma, k, &|v| loss(&z, v, &beta)))
                        .collect();
                    let want_db: Vec<f64> = (0..width)
                        .map(|k| fd(&beta, k, &|v| loss(&z, &gamma, v)))
                        .collect();
                    assert_near(&format!("{what}: d gamma"), &dg, &want_dg, 1e-4);
                    assert_near(&format!("{what}: d beta"), &db, &want_db, 1e-4);
                } else {
                    norm_act_backward_on(path, width, &da, &z, None, act, &mut dz);
                }
                assert_near(&format!("{what}: dz"), &dz, &want_dz, 1e-4);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                outputs.push((path, [bits(&a), bits(&dz), bits(&dg), bits(&db)]));
            }
            for (path, out) in &outputs[1..] {
                assert!(out == &outputs[0].1, "{what}: {} bits differ", path.name());
            }
        }
    }

    #[test]
    fn sigmoid_is_finite_and_exact_at_the_ends() {
        assert_eq!(sigmoid(0.0), 0.5);
        assert_eq!(sigmoid(200.0), 1.0);
        assert!(sigmoid(-200.0) >= 0.0 && sigmoid(-200.0) < 1e-37);
        assert!(sigmoid(f32::NAN).is_nan());
        assert!(activate(Activation::Silu, f32::NAN).is_nan());
        assert!(activate(Activation::Relu, f32::NAN).is_nan());
        assert_eq!(activate(Activation::Relu, -0.5), 0.0);
        // The relative error grows with |y|: y log2(e) is rounded to f32 before 2^x.
        for y in [-30.0f32, -3.0, -0.1, 0.1, 3.0, 30.0] {
            let want = 1.0 / (1.0 + (-f64::from(y)).exp());
            let tol = (3e-7 + 1e-7 * f64::from(y.abs())) * want;
            let got = f64::from(sigmoid(y));
            assert!((got - want).abs() <= tol, "{y}: {got} against {want}");
        }
    }
}
