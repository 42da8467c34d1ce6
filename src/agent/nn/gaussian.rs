//! Gaussian policies: normal draws from our own [`Rng`] (never torch's), diagonal Gaussian
//! log-densities and entropies (PPO), and the tanh-squashed Gaussian (SAC).
//!
//! For a = tanh(u), u ~ N(mean, diag(std^2)), the density of a is
//! log p(a) = log N(u; mean, std) - sum_i log(1 - tanh(u_i)^2), and the correction is computed
//! as log(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2u)), exact and finite for every u, or
//! as stable-baselines3 does, log(1 - tanh(u)^2 + 1e-6) ([`SquashCorrection::Sb3`]).

use crate::rng::Rng;
use rand::Rng as _;
use tch::{Kind, Tensor};

/// ln(sqrt(2 pi)).
pub const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// A standard normal draw (Box-Muller, one of the pair).
pub fn standard_normal(rng: &mut Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>(); // (0, 1]
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `n` standard normal draws as f32.
pub fn normal_vec(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| standard_normal(rng) as f32).collect()
}

/// A `rows x cols` tensor of standard normal draws.
pub fn normal_tensor(rng: &mut Rng, rows: usize, cols: usize) -> Tensor {
    Tensor::of_slice(&normal_vec(rng, rows * cols)).reshape(&[rows as i64, cols as i64])
}

/// Per row, sum_i log N(x_i; mean_i, exp(log_std_i)). `x` and `mean` are B x A; `log_std`
/// is B x A or A (broadcast). Returns B values.
pub fn diag_gaussian_log_prob(x: &Tensor, mean: &Tensor, log_std: &Tensor) -> Tensor {
    let z = (x - mean) * (-log_std).exp();
    let per_dim = z.square() * -0.5 - log_std - LN_SQRT_2PI;
    per_dim.sum_dim_intlist(&[-1i64][..], false, Kind::Float)
}

/// sum_i (0.5 + ln sqrt(2 pi) + log_std_i) over the last dimension.
pub fn diag_gaussian_entropy(log_std: &Tensor) -> Tensor {
    (log_std + (0.5 + LN_SQRT_2PI)).sum_dim_intlist(&[-1i64][..], false, Kind::Float)
}

/// log(1 - tanh(u)^2), elementwise, in the stable form 2 (ln 2 - u - softplus(-2u)).
pub fn tanh_log_det(u: &Tensor) -> Tensor {
    let ln2 = std::f64::consts::LN_2;
    ((-u) - (u * -2.0).softplus() + ln2) * 2.0
}

/// How the squashed Gaussian's log-density corrects for the tanh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SquashCorrection {
    /// log(1 - tanh(u)^2), exact ([`tanh_log_det`]).
    #[default]
    Exact,
    /// stable-baselines3's log(1 - tanh(u)^2 + 1e-6), from the squashed action
    /// (`common/distributions.py`, `SquashedDiagGaussianDistribution.log_prob`).
    Sb3,
}

impl SquashCorrection {
    pub fn is_default(&self) -> bool {
        *self == SquashCorrection::default()
    }
}

/// SB3's epsilon inside its tanh correction.
pub const SB3_SQUASH_EPS: f64 = 1e-6;

/// A draw of the tanh-squashed Gaussian from standard normal `noise` (B x A):
/// u = mean + exp(log_std) noise, a = tanh(u). Returns (a, log p(a)) with B log-densities.
pub fn squashed_sample(mean: &Tensor, log_std: &Tensor, noise: &Tensor) -> (Tensor, Tensor) {
    squashed_sample_with(mean, log_std, noise, SquashCorrection::Exact)
}

/// [`squashed_sample`] with the given tanh correction. The exact one keeps its operations'
/// order, which autograd's gradient sums follow (taking the tanh first changes the bits).
pub fn squashed_sample_with(
    mean: &Tensor,
    log_std: &Tensor,
    noise: &Tensor,
    correction: SquashCorrection,
) -> (Tensor, Tensor) {
    let u = mean + log_std.exp() * noise;
    let gauss = diag_gaussian_log_prob(&u, mean, log_std);
    match correction {
        SquashCorrection::Exact => {
            let log_prob =
                gauss - tanh_log_det(&u).sum_dim_intlist(&[-1i64][..], false, Kind::Float);
            (u.tanh(), log_prob)
        }
        SquashCorrection::Sb3 => {
            let a = u.tanh();
            let log_det = (((-a.square()) + 1.0) + SB3_SQUASH_EPS).log();
            (
                a,
                gauss - log_det.sum_dim_intlist(&[-1i64][..], false, Kind::Float),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn normal_draws_have_unit_moments() {
        let mut rng = stream(3, "gaussian-test", 0);
        let x: Vec<f64> = (0..200_000).map(|_| standard_normal(&mut rng)).collect();
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64;
        // Standard errors: 1/sqrt(n) = 0.0022 for the mean, sqrt(2/n) = 0.0032 for the variance.
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.015, "{var}");
    }
}
