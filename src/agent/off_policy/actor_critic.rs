//! Pieces only the actor-critic baselines (TD3, SAC) share: critics on (input, action) and
//! uniform warm-up actions.

use crate::agent::nn::layers::{backward, forward, Precision, Workspace};
use crate::agent::nn::nets::Mlp;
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

/// [`min_q`] with each critic's layer outputs in its own reused buffers (the same bits); `work`
/// holds one workspace per critic.
pub fn min_q_with(critics: &[Mlp], x: &Tensor, a: &Tensor, work: &mut [Workspace]) -> Tensor {
    assert_eq!(work.len(), critics.len(), "one workspace per critic");
    tch::no_grad(|| {
        let xa = Tensor::cat(&[x, a], 1);
        let mut q: Option<Tensor> = None;
        for (c, ws) in critics.iter().zip(work.iter_mut()) {
            let (out, _) = forward(c, &xa, &[], Precision::F32, false, Some(ws));
            let out = out.reshape(&[-1]);
            q = Some(match q {
                Some(m) => m.minimum(&out),
                None => out.copy(),
            });
        }
        q.expect("at least one critic")
    })
}

/// Workspaces for `n` critics.
pub fn workspaces(n: usize) -> Vec<Workspace> {
    (0..n).map(|_| Workspace::default()).collect()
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
/// [`crate::agent::nn::layers`] instead of autograd: dL/dQ_i = scale 2 w (Q_i - y) / B. Returns the loss
/// and Q_1 (B values, valid until the next pass through `work`). Builds no autograd graph.
/// Each critic's passes use its workspace in `work` (the same bits as without).
pub fn critic_loss_and_gradients(
    critics: &[Mlp],
    xa: &Tensor,
    y: &Tensor,
    bt: &crate::agent::batch::BatchTensors,
    scale: f64,
    grads: &[Tensor],
    work: &mut [Workspace],
) -> (Tensor, Tensor) {
    assert_eq!(work.len(), critics.len(), "one workspace per critic");
    let per_critic = grads.len() / critics.len();
    tch::no_grad(|| {
        let mut loss: Option<Tensor> = None;
        let mut q1 = None;
        for (i, (c, ws)) in critics.iter().zip(work.iter_mut()).enumerate() {
            let (q, tape) = forward(c, xa, &[], Precision::F32, true, Some(&mut *ws));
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
                Some(ws),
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
        let mut ties = hits[0].copy();
        for h in &hits[1..] {
            ties += h;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::batch::BatchTensors;
    use crate::agent::nn::nets::{to_vec, Init};
    use crate::rng::stream;
    use rand::Rng as _;

    const B: usize = 9;
    const X: usize = 4;
    const A: usize = 3;

    fn draw(rng: &mut crate::rng::Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(-1.0f32..1.0)).collect()
    }

    fn critics() -> Vec<Mlp> {
        (0..2)
            .map(|i| {
                Mlp::new(
                    &[X + A, 8, 6, 1],
                    |_| Init::TorchDefault,
                    &mut stream(5, "ac-test", i),
                )
            })
            .collect()
    }

    fn rows(v: Vec<f32>, cols: usize) -> Tensor {
        Tensor::of_slice(&v).reshape(&[B as i64, cols as i64])
    }

    fn max_rel(got: &[f32], want: &[f32]) -> f32 {
        let scale = want.iter().fold(0f32, |m, w| m.max(w.abs()));
        got.iter()
            .zip(want)
            .map(|(g, w)| (g - w).abs() / scale)
            .fold(0f32, f32::max)
    }

    #[test]
    fn action_gradient_of_the_min_q_term_is_autograds() {
        let mut rng = stream(6, "ac-test/data", 0);
        let cs = critics();
        let x = rows(draw(&mut rng, B * X), X);
        let a = rows(draw(&mut rng, B * A), A).set_requires_grad(true);
        let (value, grad) = neg_mean_min_q_and_action_gradient(&cs, &x, &a);
        let want = -min_q(&cs, &x, &a).mean(Kind::Float);
        let want_grad = Tensor::run_backward(&[&want], &[&a], false, false);
        assert_eq!(
            value.double_value(&[]),
            want.double_value(&[]),
            "forward bits"
        );
        let (g, w) = (to_vec(&grad), to_vec(&want_grad[0]));
        assert!(g.iter().any(|&v| v != 0.0));
        let err = max_rel(&g, &w);
        assert!(err < 1e-6, "relative error {err}");
    }

    #[test]
    fn critic_loss_gradients_are_autograds_with_and_without_weights() {
        let mut rng = stream(7, "ac-test/data", 0);
        let cs = critics();
        for weighted in [false, true] {
            let weights: Vec<f32> = (0..B).map(|_| rng.gen_range(0.2f32..1.5)).collect();
            let bt = BatchTensors {
                size: B,
                x: rows(draw(&mut rng, B * X), X),
                x_next: rows(draw(&mut rng, B * X), X),
                action: rows(draw(&mut rng, B * A), A),
                reward: Tensor::of_slice(&draw(&mut rng, B)),
                done: Tensor::zeros(&[B as i64], (Kind::Float, tch::Device::Cpu)),
                weights: weighted.then(|| Tensor::of_slice(&weights)),
            };
            let y = Tensor::of_slice(&draw(&mut rng, B));
            let xa = Tensor::cat(&[&bt.x, &bt.action], 1);
            let grads: Vec<Tensor> = cs
                .iter()
                .flat_map(crate::agent::nn::layers::gradient_buffers)
                .collect();
            let mut work = workspaces(cs.len());
            let (loss, q1) = critic_loss_and_gradients(&cs, &xa, &y, &bt, 0.5, &grads, &mut work);
            let params: Vec<Tensor> = cs.iter().flat_map(Mlp::parameters).collect();
            let want = cs
                .iter()
                .map(|c| bt.mse(&c.forward(&xa).reshape(&[-1]), &y))
                .reduce(|a, b| a + b)
                .unwrap()
                * 0.5;
            let want_grads = Tensor::run_backward(&[&want], &params, false, false);
            assert_eq!(loss.double_value(&[]), want.double_value(&[]), "loss bits");
            assert_eq!(to_vec(&q1), to_vec(&q_value(&cs[0], &bt.x, &bt.action)));
            let got: Vec<f32> = grads.iter().flat_map(to_vec).collect();
            let want: Vec<f32> = want_grads.iter().flat_map(to_vec).collect();
            let err = max_rel(&got, &want);
            assert!(err < 1e-6, "weighted {weighted}: relative error {err}");
        }
    }
}
