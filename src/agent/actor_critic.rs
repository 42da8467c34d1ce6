//! Pieces only the actor-critic baselines (TD3, SAC) share: critics on (input, action) and
//! uniform warm-up actions.

use super::nets::Mlp;
use tch::{Kind, Tensor};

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

/// Q(xa) of `critic` (B values) and its hidden activations, for [`action_gradient`]; no graph.
/// The forward pass is `linear`'s (`addmm`), so Q has autograd's bits.
pub fn q_keeping_activations(critic: &Mlp, xa: &Tensor) -> (Tensor, Vec<Tensor>) {
    tch::no_grad(|| {
        let last = critic.layers.len() - 1;
        let mut hidden = Vec::with_capacity(last);
        let mut h = xa.shallow_clone();
        for layer in &critic.layers[..last] {
            let mut z = layer.bias.addmm(&h, &layer.weight.tr());
            let _ = z.relu_();
            hidden.push(z.shallow_clone());
            h = z;
        }
        let out = &critic.layers[last];
        (out.bias.addmm(&h, &out.weight.tr()).reshape(&[-1]), hidden)
    })
}

/// sum_b dq_b dQ(x_b, a_b)/da_b for a critic on x ++ a (`x_dim` input columns first): the
/// input gradient of the action columns only, by hand (no weight gradients), from the
/// activations of [`q_keeping_activations`]. `dq` holds B values; returns B x A.
pub fn action_gradient(critic: &Mlp, hidden: &[Tensor], dq: &Tensor, x_dim: usize) -> Tensor {
    tch::no_grad(|| {
        let mut d = dq.reshape(&[-1, 1]);
        for l in (1..critic.layers.len()).rev() {
            let dh = d.mm(&critic.layers[l].weight);
            d = hidden[l - 1].threshold_backward(&dh, 0.0);
        }
        let w0 = &critic.layers[0].weight;
        let a_dim = w0.size()[1] - x_dim as i64;
        d.mm(&w0.narrow(1, x_dim as i64, a_dim))
    })
}

/// For the actor loss term -mean_b min_i Q_i(x_b, a_b): its value and its gradient with
/// respect to the actions (B x A), by hand through the critics ([`action_gradient`]). The
/// minimum's gradient goes to the smallest Q, split evenly among ties.
pub fn neg_mean_min_q_and_action_gradient(
    critics: &[Mlp],
    x: &Tensor,
    a: &Tensor,
) -> (Tensor, Tensor) {
    tch::no_grad(|| {
        let x_dim = x.size()[1] as usize;
        let xa = Tensor::cat(&[x, &a.detach()], 1);
        let runs: Vec<(Tensor, Vec<Tensor>)> = critics
            .iter()
            .map(|c| q_keeping_activations(c, &xa))
            .collect();
        let mut q_min = runs[0].0.shallow_clone();
        for (q, _) in &runs[1..] {
            q_min = q_min.minimum(q);
        }
        let hits: Vec<Tensor> = runs
            .iter()
            .map(|(q, _)| q.eq_tensor(&q_min).to_kind(Kind::Float))
            .collect();
        let mut ties = hits[0].shallow_clone();
        for h in &hits[1..] {
            ties = ties + h;
        }
        let b = x.size()[0] as f64;
        let mut grad: Option<Tensor> = None;
        for ((c, (_, hidden)), hit) in critics.iter().zip(&runs).zip(&hits) {
            let dq = hit / &ties * (-1.0 / b);
            let g = action_gradient(c, hidden, &dq, x_dim);
            grad = Some(match grad {
                Some(sum) => sum + g,
                None => g,
            });
        }
        (-q_min.mean(Kind::Float), grad.expect("at least one critic"))
    })
}
