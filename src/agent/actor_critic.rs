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

/// The critics' loss `scale * sum_i mse(Q_i(xa), y)` (IS-weighted as `bt.mse`) and its
/// gradient with respect to every critic parameter, written into `grads` (per critic, weight
/// then bias per layer: [`Mlp::parameters`] order), by the hand-written passes of
/// [`super::layers`] instead of autograd: dL/dQ_i = scale 2 w (Q_i - y) / B. Returns the loss
/// and Q_1 (B values). Builds no autograd graph.
pub fn critic_loss_and_gradients(
    critics: &[Mlp],
    xa: &Tensor,
    y: &Tensor,
    bt: &super::batch::BatchTensors,
    scale: f64,
    grads: &[Tensor],
) -> (Tensor, Tensor) {
    use super::layers::{backward, forward, Precision};
    let per_critic = grads.len() / critics.len();
    tch::no_grad(|| {
        let mut loss: Option<Tensor> = None;
        let mut q1 = None;
        for (i, c) in critics.iter().enumerate() {
            let (q, tape) = forward(c, xa, &[], Precision::F32, true);
            let q = q.reshape(&[-1]);
            let mut dq = (&q - y) * (2.0 * scale / bt.size as f64);
            if let Some(w) = &bt.weights {
                dq *= w;
            }
            let tape = tape.expect("recorded");
            backward(
                c,
                tape,
                &dq.reshape(&[-1, 1]),
                &grads[i * per_critic..(i + 1) * per_critic],
            );
            let l = bt.mse(&q, y);
            loss = Some(match loss {
                Some(sum) => sum + l,
                None => l,
            });
            if i == 0 {
                q1 = Some(q);
            }
        }
        (
            loss.expect("at least one critic") * scale,
            q1.expect("at least one critic"),
        )
    })
}
