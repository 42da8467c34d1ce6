//! `simd::tanh_in_place`: close to f64 tanh (relative 2e-7, measured 1.44e-7: under 3 units in the last place)
//! on a dense grid over [-12, 12] and on tiny inputs, exact at the special values, odd, and the
//! same bits on every kernel path.

use panda_rl::agent::simd::{tanh_in_place, tanh_in_place_on, KernelPath};

fn grid() -> Vec<f32> {
    let mut x: Vec<f32> = (0..=2_400_000).map(|i| -12.0 + i as f32 * 1e-5).collect();
    x.extend((1..=10_000).map(|i| i as f32 * 1e-7));
    x.extend([0.999_999_9, 1.0, 1.000_000_1, 9.0, 9.02, 40.0, 1e-30, 1e-40]);
    x
}

#[test]
fn tanh_is_within_2e_7_relative_of_f64() {
    let x = grid();
    let mut got = x.clone();
    tanh_in_place(&mut got);
    let mut worst = (0f64, 0f32);
    for (&xi, &g) in x.iter().zip(&got) {
        let want = f64::from(xi).tanh();
        let rel = if want == 0.0 {
            f64::from(g).abs()
        } else {
            (f64::from(g) - want).abs() / want.abs()
        };
        if rel > worst.0 {
            worst = (rel, xi);
        }
    }
    assert!(
        worst.0 < 2e-7,
        "worst relative error {} at {}",
        worst.0,
        worst.1
    );
    // Not the identity or a copy of f32::tanh by accident: some error is left.
    assert!(worst.0 > 1e-8, "suspiciously exact: {}", worst.0);
}

#[test]
fn tanh_special_values_and_symmetry() {
    let mut v = vec![
        0.0,
        -0.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        20.0,
        -20.0,
        f32::NAN,
    ];
    tanh_in_place(&mut v);
    assert_eq!(v[0].to_bits(), 0f32.to_bits());
    assert_eq!(v[1].to_bits(), (-0f32).to_bits());
    assert_eq!(&v[2..6], &[1.0, -1.0, 1.0, -1.0]);
    assert!(v[6].is_nan());
    let x = grid();
    let (mut pos, mut neg) = (x.clone(), x.iter().map(|v| -v).collect::<Vec<f32>>());
    tanh_in_place(&mut pos);
    tanh_in_place(&mut neg);
    assert!(pos
        .iter()
        .zip(&neg)
        .all(|(p, n)| p.to_bits() == (-n).to_bits()));
}

#[test]
fn tanh_gives_the_baseline_bits_on_every_path() {
    let x = grid();
    let mut want = x.clone();
    tanh_in_place_on(KernelPath::Baseline, &mut want);
    for path in KernelPath::available() {
        let mut got = x.clone();
        tanh_in_place_on(path, &mut got);
        let same = got
            .iter()
            .zip(&want)
            .all(|(g, w)| g.to_bits() == w.to_bits());
        assert!(same, "{} differs from the baseline", path.name());
    }
}
