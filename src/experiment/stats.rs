//! Small statistics for reports: smoothing, Student-t intervals across seeds and the chi-square
//! tail of the log-rank test.

/// Trailing rolling mean over up to `window` points (the first points use what exists).
pub fn rolling_mean(xs: &[f64], window: usize) -> Vec<f64> {
    let w = window.max(1);
    (0..xs.len())
        .map(|i| {
            let lo = (i + 1).saturating_sub(w);
            let s = &xs[lo..=i];
            s.iter().sum::<f64>() / s.len() as f64
        })
        .collect()
}

/// A success-rate threshold as an exact decimal, in millionths (0.8: 800000), so that a
/// window's success count is compared with it in integers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Threshold {
    millionths: u64,
}

impl Threshold {
    /// None unless `t` lies in [0, 1] and has at most 6 decimals.
    pub fn exact(t: f64) -> Option<Threshold> {
        let m = (t * 1e6).round();
        (t.is_finite() && (0.0..=1e6).contains(&m) && m / 1e6 == t).then_some(Threshold {
            millionths: m as u64,
        })
    }

    /// successes / episodes >= the threshold, exactly.
    pub fn reached_by(self, successes: u64, episodes: u64) -> bool {
        u128::from(successes) * 1_000_000 >= u128::from(self.millionths) * u128::from(episodes)
    }
}

const T975: [f64; 30] = [
    12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281, 2.2010,
    2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860, 2.0796, 2.0739, 2.0687,
    2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
];

/// The 0.975 quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    assert!(df >= 1, "t quantile needs at least one degree of freedom");
    if df <= 30 {
        T975[df - 1]
    } else {
        // Cornish-Fisher expansion around the normal quantile.
        let z: f64 = 1.959_964;
        let d = df as f64;
        z + (z.powi(3) + z) / (4.0 * d)
            + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * d * d)
    }
}

/// Mean and 95% Student-t interval; the interval is NaN for fewer than two values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanCi {
    pub n: usize,
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
}

pub fn mean_ci(xs: &[f64]) -> MeanCi {
    let n = xs.len();
    if n == 0 {
        return MeanCi {
            n,
            mean: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return MeanCi {
            n,
            mean,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
    let half = t975(n - 1) * (var / n as f64).sqrt();
    MeanCi {
        n,
        mean,
        lo: mean - half,
        hi: mean + half,
    }
}

/// The complementary error function: 1 - erf(x) from a series of positive terms below 1, a
/// continued fraction (200 terms) from 1 on; relative error below 1e-14 either way.
pub fn erfc(x: f64) -> f64 {
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    let scale = (-x * x).exp() / std::f64::consts::PI.sqrt();
    if x < 1.0 {
        // erf(x) = 2 / sqrt(pi) e^(-x^2) sum_n 2^n x^(2n+1) / (1 * 3 * ... * (2n+1))
        let (mut term, mut sum) = (x, x);
        for n in 1..200 {
            term *= 2.0 * x * x / (2 * n + 1) as f64;
            sum += term;
            if term < 1e-17 * sum {
                break;
            }
        }
        1.0 - 2.0 * scale * sum
    } else {
        // erfc(x) = e^(-x^2) / sqrt(pi) / (x + (1/2) / (x + (2/2) / (x + (3/2) / (x + ...))))
        let mut f = x;
        for k in (1..=200).rev() {
            f = x + (k as f64 / 2.0) / f;
        }
        scale / f
    }
}

/// P(X >= x) for X chi-square with one degree of freedom: erfc(sqrt(x / 2)).
pub fn chi_square_1_sf(x: f64) -> f64 {
    if x <= 0.0 {
        1.0
    } else {
        erfc((x / 2.0).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolling_and_interval_match_hand_values() {
        assert_eq!(
            rolling_mean(&[0.0, 1.0, 2.0, 3.0], 2),
            vec![0.0, 0.5, 1.5, 2.5]
        );
        let c = mean_ci(&[1.0, 2.0, 3.0]);
        assert_eq!(c.mean, 2.0);
        // sd = 1, se = 1/sqrt(3), t(2) = 4.3027
        assert!((c.hi - (2.0 + 4.3027 / 3f64.sqrt())).abs() < 1e-12);
        assert!((t975(60) - 2.0003).abs() < 1e-3);
        assert!((t975(120) - 1.9799).abs() < 1e-3);
        assert!(mean_ci(&[1.0]).lo.is_nan());
    }

    #[test]
    fn erfc_and_chi_square_tail_match_reference_values() {
        // Reference values: Python's math.erfc (glibc).
        let cases = [
            (0.1, 0.887_537_083_981_715_2),
            (1.0, 0.157_299_207_050_285_13),
            (2.5, 0.000_406_952_017_444_958_9),
            (3.0, 2.209_049_699_858_543_8e-5),
            (5.0, 1.537_459_794_428_035_1e-12),
        ];
        for (x, want) in cases {
            let got = erfc(x);
            assert!(
                (got - want).abs() <= 1e-12 * want,
                "erfc({x}) = {got}, not {want}"
            );
            assert!((erfc(-x) - (2.0 - want)).abs() <= 1e-15, "erfc(-{x})");
        }
        assert_eq!(erfc(0.0), 1.0);
        // 3.841458820694124 is the 0.95 quantile of chi-square with 1 degree of freedom.
        assert!((chi_square_1_sf(3.841_458_820_694_124) - 0.05).abs() < 1e-13);
        assert_eq!(chi_square_1_sf(0.0), 1.0);
    }

    #[test]
    fn thresholds_compare_counts_exactly() {
        let t = Threshold::exact(0.8).unwrap();
        // 40 of 50 is 0.8 exactly (as a float mean of 0.7, 0.6, 0.8, 1.0 and 0.9 it is
        // 0.7999999999999999); 39 of 50 and 799999 of 1000000 are below.
        assert!(t.reached_by(40, 50));
        assert!(!t.reached_by(39, 50));
        assert!(!t.reached_by(799_999, 1_000_000));
        assert!(t.reached_by(800_000, 1_000_000));
        // A hair above 0.8: 40 of 50 no longer reaches it.
        assert!(!Threshold::exact(0.800_001).unwrap().reached_by(40, 50));
        assert!(Threshold::exact(1.0).unwrap().reached_by(5, 5));
        // More than 6 decimals, or outside [0, 1]: not a threshold the report can compare.
        assert_eq!(Threshold::exact(0.8 + 1e-9), None);
        assert_eq!(Threshold::exact(1.5), None);
        assert_eq!(Threshold::exact(f64::NAN), None);
    }
}
