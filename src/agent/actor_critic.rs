//! Pieces only the actor-critic baselines (TD3, SAC) share: critics on (input, action) and
//! uniform warm-up actions.

use super::nets::Mlp;
use tch::Tensor;

/// Q(x, a) of a critic whose input is x ++ a; B values.
pub fn q_value(critic: &Mlp, x: &Tensor, a: &Tensor) -> Tensor {
    critic.forward(&Tensor::cat(&[x, a], 1)).reshape(&[-1])
}

/// Elementwise minimum of the critics' Q(x, a).
pub fn min_q(critics: &[Mlp], x: &Tensor, a: &Tensor) -> Tensor {
    let xa = Tensor::cat(&[x, a], 1);
    let mut q = critics[0].forward(&xa).reshape(&[-1]);
    for c in &critics[1..] {
        q = q.minimum(&c.forward(&xa).reshape(&[-1]));
    }
    q
}

/// Uniform actions in [-1, 1]^A.
pub fn uniform_action(rng: &mut crate::rng::Rng, action_dim: usize) -> Vec<f32> {
    use rand::Rng as _;
    (0..action_dim)
        .map(|_| rng.gen_range(-1.0f32..=1.0))
        .collect()
}
