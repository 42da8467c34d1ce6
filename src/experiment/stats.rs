//! Small statistics for reports: smoothing and Student-t intervals across seeds.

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
}
