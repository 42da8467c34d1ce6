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

/// One batch of squashed-Gaussian draws a = tanh(mean + exp(clamp(raw_log_std)) noise), each
/// B x A row-major, as [`squashed_objective_gradient`] needs them.
pub struct SquashedDraws<'a> {
    pub action_dim: usize,
    /// The actor's log_std outputs before the clamp to `log_std_bounds`.
    pub raw_log_std: &'a [f32],
    pub log_std_bounds: (f64, f64),
    pub noise: &'a [f32],
    /// The squashed actions tanh(u).
    pub action: &'a [f32],
    pub correction: SquashCorrection,
}

/// The gradient of `w sum_b log p(a_b) + sum_bi d_action_bi a_bi` with respect to the actor's
/// outputs, written to `d_out` as B rows [d mean (A) | d raw log_std (A)]: SAC's actor
/// objective in closed form. The Gaussian term is -log_std - noise^2/2 - ln sqrt(2 pi) per
/// entry, so its gradient is -1 in log_std and 0 in the mean; -log(1 - tanh(u)^2) has
/// derivative 2 tanh(u) (with SB3's epsilon, 2 a (1 - a^2) / (1 - a^2 + eps)); da/du = 1 - a^2,
/// du/dmean = 1, du/dlog_std = exp(log_std) noise; the clamp passes the gradient where
/// lo <= raw <= hi, as torch's does.
pub fn squashed_objective_gradient(
    draws: &SquashedDraws,
    d_action: &[f32],
    w: f32,
    d_out: &mut [f32],
) {
    let (n, a_dim) = (draws.action.len(), draws.action_dim);
    assert!(
        a_dim > 0
            && n % a_dim == 0
            && draws.raw_log_std.len() == n
            && draws.noise.len() == n
            && d_action.len() == n,
        "squashed gradient: every input must be B x A"
    );
    assert_eq!(
        d_out.len(),
        2 * n,
        "squashed gradient: d_out must be B x 2A"
    );
    let (lo, hi) = (draws.log_std_bounds.0 as f32, draws.log_std_bounds.1 as f32);
    let eps = SB3_SQUASH_EPS as f32;
    let rows = draws
        .raw_log_std
        .chunks_exact(a_dim)
        .zip(draws.noise.chunks_exact(a_dim))
        .zip(draws.action.chunks_exact(a_dim))
        .zip(d_action.chunks_exact(a_dim));
    for ((((raw, noise), action), d_a), out) in rows.zip(d_out.chunks_exact_mut(2 * a_dim)) {
        let (d_mean, d_log_std) = out.split_at_mut(a_dim);
        for i in 0..a_dim {
            let a = action[i];
            let one_minus = 1.0 - a * a;
            let d_log_det = match draws.correction {
                SquashCorrection::Exact => 2.0 * a,
                SquashCorrection::Sb3 => 2.0 * a * one_minus / (one_minus + eps),
            };
            let d_u = w * d_log_det + d_a[i] * one_minus;
            d_mean[i] = d_u;
            d_log_std[i] = if (lo..=hi).contains(&raw[i]) {
                d_u * raw[i].exp() * noise[i] - w
            } else {
                0.0
            };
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

    /// The closed-form gradient is autograd's through the clamp and `squashed_sample_with`,
    /// with log_std entries inside, beyond and on the clamp's bounds, for both corrections.
    #[test]
    fn squashed_objective_gradient_is_autograds() {
        let (b, a) = (5usize, 3usize);
        let (lo, hi) = (-2.0f64, 0.5f64);
        let mut rng = stream(8, "gaussian-test", 1);
        let mut draw = |n: usize, lo: f32, hi: f32| -> Vec<f32> {
            (0..n).map(|_| rng.gen_range(lo..hi)).collect()
        };
        let mean = draw(b * a, -1.5, 1.5);
        let mut raw = draw(b * a, -3.0, 1.5);
        raw[0] = lo as f32;
        raw[1] = hi as f32;
        let noise = draw(b * a, -2.0, 2.0);
        let d_action = draw(b * a, -1.0, 1.0);
        let w = 0.37f32;
        let clamped = raw
            .iter()
            .filter(|&&r| r < lo as f32 || r > hi as f32)
            .count();
        assert!(clamped >= 2, "the case must clamp some entries");
        let shape = [b as i64, a as i64];
        for correction in [SquashCorrection::Exact, SquashCorrection::Sb3] {
            let m = Tensor::of_slice(&mean)
                .reshape(&shape)
                .set_requires_grad(true);
            let r = Tensor::of_slice(&raw)
                .reshape(&shape)
                .set_requires_grad(true);
            let z = Tensor::of_slice(&noise).reshape(&shape);
            let (act, log_p) = squashed_sample_with(&m, &r.clamp(lo, hi), &z, correction);
            let d_a = Tensor::of_slice(&d_action).reshape(&shape);
            let objective = log_p.sum(Kind::Float) * f64::from(w) + (&act * &d_a).sum(Kind::Float);
            objective.backward();
            let want = Vec::<f32>::from(&Tensor::cat(&[m.grad(), r.grad()], 1));
            let action = Vec::<f32>::from(&act.detach());
            let mut got = vec![0f32; 2 * b * a];
            let draws = SquashedDraws {
                action_dim: a,
                raw_log_std: &raw,
                log_std_bounds: (lo, hi),
                noise: &noise,
                action: &action,
                correction,
            };
            squashed_objective_gradient(&draws, &d_action, w, &mut got);
            for (k, (&g, &e)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (g - e).abs() <= 2e-6 * (1.0 + e.abs()),
                    "{correction:?} entry {k}: {g} against autograd's {e}"
                );
            }
            let zeros = want.iter().filter(|&&e| e == 0.0).count();
            assert_eq!(
                zeros, clamped,
                "{correction:?}: the clamped entries have no gradient"
            );
        }
    }
}
