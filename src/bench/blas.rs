//! `runner bench blas`: the OpenBLAS core this process runs on, its f32 matmul rate, and
//! whether its products at the learners' shapes are accurate, checked against an f64
//! reference computed here.

use super::{matmul_rate, uniform_vec, PAPER_MATMUL};
use crate::agent::nn::nets::to_vec;
use crate::rng::{stream, Rng};
use crate::system;
use std::io::Write;
use tch::Tensor;

/// Batch rows of the products: acting (1, 2), the CPU studies' batch and the paper's.
pub const BATCHES: &[usize] = &[1, 2, 128, 256];
/// Layer widths: action (8), the tasks' inputs (27, 35), RBF-DQN's centroids (100), the
/// studies' hidden layers (256), SB3's TD3 (400, 300) and the paper's (512) and location head
/// (800 = 100 centroids x 8).
pub const WIDTHS: &[usize] = &[8, 27, 35, 100, 256, 300, 400, 512, 800];

/// The three ways the learners' hand-written passes call the BLAS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// bias + x W^T (a layer's forward, `addmm` on a transposed weight).
    Forward,
    /// d W (the gradient into a layer's input).
    InputGradient,
    /// d^T h (a weight's gradient: the batch is the inner dimension).
    WeightGradient,
}

pub const LAYOUTS: [Layout; 3] = [
    Layout::Forward,
    Layout::InputGradient,
    Layout::WeightGradient,
];

/// The worst error of one product: max over entries of |c - c_exact| / (|a| |b| + |bias|)_ij
/// in units of u = 2^-24, and that over k (a correct f32 product in any summation order stays
/// within gamma_k = k u / (1 - k u) of it, so the fraction is below 1.0001).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProductError {
    pub ulps: f64,
    pub of_bound: f64,
}

/// The error of `c` (m x n, row-major) as the product of `a` (m x k) and `b` (k x n), both
/// row-major, plus `bias` (n, added to every row) when given; the reference sums in f64,
/// whose own error is below 2^-29 of f32's bound at these k.
pub fn product_error(
    a: &[f32],
    b: &[f32],
    bias: Option<&[f32]>,
    c: &[f32],
    (m, k, n): (usize, usize, usize),
) -> ProductError {
    assert_eq!(a.len(), m * k, "a must be m x k");
    assert_eq!(b.len(), k * n, "b must be k x n");
    assert_eq!(c.len(), m * n, "c must be m x n");
    let mut exact = vec![0f64; n];
    let mut scale = vec![0f64; n];
    let mut worst = 0f64;
    for i in 0..m {
        match bias {
            Some(v) => {
                for j in 0..n {
                    exact[j] = f64::from(v[j]);
                    scale[j] = f64::from(v[j]).abs();
                }
            }
            None => {
                exact.fill(0.0);
                scale.fill(0.0);
            }
        }
        for p in 0..k {
            let x = f64::from(a[i * k + p]);
            for j in 0..n {
                let y = f64::from(b[p * n + j]);
                exact[j] += x * y;
                scale[j] += (x * y).abs();
            }
        }
        for j in 0..n {
            let err = (f64::from(c[i * n + j]) - exact[j]).abs();
            let r = if scale[j] > 0.0 {
                err / scale[j]
            } else if err == 0.0 {
                0.0
            } else {
                f64::INFINITY
            };
            if r.is_nan() {
                worst = f64::INFINITY;
            } else {
                worst = worst.max(r);
            }
        }
    }
    let ulps = worst * 2f64.powi(24);
    // The bias's addition is one more rounding.
    let terms = k + usize::from(bias.is_some());
    ProductError {
        ulps,
        of_bound: ulps / terms as f64,
    }
}

fn tensor(v: &[f32], rows: usize, cols: usize) -> Tensor {
    Tensor::of_slice(v).reshape(&[rows as i64, cols as i64])
}

fn transpose(v: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0f32; v.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = v[r * cols + c];
        }
    }
    t
}

/// One product in `layout` at (m, k, n) on uniform inputs, run through LibTorch as the
/// learners call it, and its error.
pub fn check_product(
    rng: &mut Rng,
    layout: Layout,
    (m, k, n): (usize, usize, usize),
) -> ProductError {
    let a = uniform_vec(rng, m * k);
    let b = uniform_vec(rng, k * n);
    match layout {
        Layout::Forward => {
            // W is n x k and the product x W^T.
            let w = transpose(&b, k, n);
            let bias = uniform_vec(rng, n);
            let c = Tensor::of_slice(&bias).addmm(&tensor(&a, m, k), &tensor(&w, n, k).tr());
            product_error(&a, &b, Some(&bias), &to_vec(&c), (m, k, n))
        }
        Layout::InputGradient => {
            let c = tensor(&a, m, k).mm(&tensor(&b, k, n));
            product_error(&a, &b, None, &to_vec(&c), (m, k, n))
        }
        Layout::WeightGradient => {
            // d is k x m (the batch's k rows first) and the product d^T h.
            let d = transpose(&a, m, k);
            let c = tensor(&d, k, m).tr().mm(&tensor(&b, k, n));
            product_error(&a, &b, None, &to_vec(&c), (m, k, n))
        }
    }
}

/// The worst product over every layout, batch and pair of widths: its error, layout and shape,
/// and how many products were checked.
pub fn check_all(rng: &mut Rng) -> (ProductError, Layout, (usize, usize, usize), usize) {
    let mut worst: Option<(ProductError, Layout, (usize, usize, usize))> = None;
    let mut count = 0;
    for &layout in &LAYOUTS {
        for &batch in BATCHES {
            if layout == Layout::WeightGradient && batch < 8 {
                // Acting (batch 1 or 2) computes no gradients.
                continue;
            }
            for &w1 in WIDTHS {
                for &w2 in WIDTHS {
                    // A weight's gradient sums over the batch: (out x B) @ (B x in).
                    let shape = match layout {
                        Layout::WeightGradient => (w1, batch, w2),
                        _ => (batch, w1, w2),
                    };
                    let e = check_product(rng, layout, shape);
                    count += 1;
                    // product_error gives no NaN (a NaN entry is infinitely far off).
                    if worst.is_none_or(|(w, _, _)| e.of_bound > w.of_bound) {
                        worst = Some((e, layout, shape));
                    }
                }
            }
        }
    }
    let (e, layout, shape) = worst.expect("at least one product");
    (e, layout, shape, count)
}

/// Prints the core, the reference product's rate and the accuracy check; fails when a
/// product is outside the bound.
pub fn run(seconds: f64, out: &mut impl Write) -> anyhow::Result<()> {
    let core = system::blas_core();
    let how = if core == "auto" {
        "OpenBLAS picked it; `OPENBLAS_VERBOSE=2` makes it print which"
    } else {
        "forced by OPENBLAS_CORETYPE"
    };
    writeln!(
        out,
        "blas core {core} ({how}); blas threads {}; {}",
        system::blas_threads(),
        system::blas_library()
    )?;
    let mut rng = stream(0, "bench/blas", 0);
    let (rate, t) = matmul_rate(&mut rng, PAPER_MATMUL, seconds, 5);
    let (m, k, n) = PAPER_MATMUL;
    writeln!(
        out,
        "matmul {m}x{k} @ {k}x{n}: {}, {:.1} GFLOP/s",
        t.show_ms(),
        rate / 1e9
    )?;
    let (e, layout, (m, k, n), count) = check_all(&mut rng);
    let verdict = if e.of_bound <= 1.0 { "PASS" } else { "FAIL" };
    writeln!(
        out,
        "accuracy: {count} f32 products (bias + x W^T, d W over batch rows, d^T h summed over \
         the batch; batch {BATCHES:?}, widths {WIDTHS:?}) against an f64 reference: worst error {:.2} u (u = 2^-24) of the entries' \
         |a||b|, {:.4} of the bound k u, at {layout:?} {m}x{k} @ {k}x{n}: {verdict}",
        e.ulps, e.of_bound
    )?;
    if verdict == "FAIL" {
        anyhow::bail!(
            "the BLAS core {core} computed {layout:?} {m}x{k} @ {k}x{n} {:.1} u off, outside \
             the bound of a correct f32 product ({k} u): do not train on it",
            e.ulps
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_error_is_measured_in_units_of_the_entries_scale() {
        // a = [[1, -2], [3, 4]], b = [[0.5, 1], [-1, 2]]: a b = [[2.5, -3], [-2.5, 11]], and
        // |a||b| = [[2.5, 5], [5.5, 11]].
        let (a, b) = ([1.0, -2.0, 3.0, 4.0], [0.5, 1.0, -1.0, 2.0]);
        let exact = [2.5f32, -3.0, -2.5, 11.0];
        let e = product_error(&a, &b, None, &exact, (2, 2, 2));
        assert_eq!(e.ulps, 0.0);
        // Entry (1, 0) off by 2^-20 (exact in f32 beside -2.5), 16 u of 2^-24 on the scale 1:
        // 16 / 5.5 u of its scale, and the bound is k = 2 u.
        let mut c = exact;
        c[2] += 2f32.powi(-20);
        let e = product_error(&a, &b, None, &c, (2, 2, 2));
        assert!((e.ulps - 16.0 / 5.5).abs() < 1e-9, "{e:?}");
        assert!((e.of_bound - 16.0 / 5.5 / 2.0).abs() < 1e-9, "{e:?}");
        // With a bias [1, -1] entry (1, 0) is -1.5 with the scale 6.5, and the bias's addition
        // is one more rounding: the bound is 3 u.
        let biased = [3.5f32, -4.0, -1.5, 10.0];
        let mut c = biased;
        c[2] += 2f32.powi(-20);
        let e = product_error(&a, &b, Some(&[1.0, -1.0]), &c, (2, 2, 2));
        assert!((e.ulps - 16.0 / 6.5).abs() < 1e-9, "{e:?}");
        assert!((e.of_bound - 16.0 / 6.5 / 3.0).abs() < 1e-9, "{e:?}");
        // A wrong product (b transposed) and a NaN are far outside the bound.
        let wrong = [2.5f32 - 0.5, -1.0 - 4.0, 1.5 - 4.0, -3.0 + 8.0];
        assert!(product_error(&a, &b, None, &wrong, (2, 2, 2)).of_bound > 1e5);
        let mut nan = exact;
        nan[3] = f32::NAN;
        assert_eq!(
            product_error(&a, &b, None, &nan, (2, 2, 2)).ulps,
            f64::INFINITY
        );
    }

    #[test]
    fn this_blas_is_within_the_bound_in_every_layout() {
        let mut rng = stream(1, "bench/blas/test", 0);
        for layout in LAYOUTS {
            for shape in [(1, 27, 256), (7, 100, 8), (128, 256, 300), (300, 128, 27)] {
                let e = check_product(&mut rng, layout, shape);
                assert!(e.of_bound <= 1.0, "{layout:?} {shape:?}: {e:?}");
            }
        }
    }
}
