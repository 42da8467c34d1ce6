//! The Q-network's forward and backward passes as direct matrix products and the `simd` room's
//! LayerNorm + activation kernel, without autograd. A [`Workspace`] holds every buffer a pass
//! at one row count needs (reused from update to update); what a pass returns lives in it until
//! the next pass through the same workspace.

use super::config::Activation;
use super::network::C2fNet;
use crate::agent::simd::{self, NormTensors};
use tch::{Kind, Tensor};

/// LayerNorm's epsilon (LibTorch's default, as the reference network).
pub(super) const LAYER_NORM_EPS: f32 = 1e-5;

/// Buffers of one network's passes at one row count.
#[derive(Debug, Default)]
pub(super) struct Workspace {
    rows: i64,
    /// Per hidden layer: the product (before LayerNorm), the activation, and with LayerNorm
    /// xhat [rows, width] and rstd [rows].
    z: Vec<Tensor>,
    a: Vec<Tensor>,
    xhat: Vec<Tensor>,
    rstd: Vec<Tensor>,
    /// The head's product [rows, D bins] and, dueling, the value head's [rows, D].
    head: Tensor,
    value: Tensor,
    /// Backward: d activation and d product per hidden layer (allocated by the first
    /// recording pass).
    da: Vec<Tensor>,
    dz: Vec<Tensor>,
    /// The last pass recorded what [`backward`] needs.
    recorded: bool,
}

fn zeros(shape: &[i64]) -> Tensor {
    Tensor::zeros(shape, tch::kind::FLOAT_CPU)
}

impl Workspace {
    /// Buffers for `rows` rows of `net`, and with `record` those of the backward pass
    /// (reallocated only when the row count changes).
    fn fit(&mut self, net: &C2fNet, rows: i64, record: bool) {
        let widths: Vec<i64> = net.hidden.iter().map(|l| l.weight.size()[0]).collect();
        let per_layer = |w: &[i64]| w.iter().map(|&h| zeros(&[rows, h])).collect::<Vec<_>>();
        if self.rows != rows || self.z.len() != net.hidden.len() {
            self.rows = rows;
            self.z = per_layer(&widths);
            self.a = per_layer(&widths);
            self.head = zeros(&[rows, net.head.weight.size()[0]]);
            self.value = match &net.value {
                Some(v) => zeros(&[rows, v.weight.size()[0]]),
                None => Tensor::new(),
            };
            (self.da, self.dz, self.xhat, self.rstd) = Default::default();
        }
        if record && self.da.is_empty() {
            self.da = per_layer(&widths);
            self.dz = per_layer(&widths);
            if !net.norms.is_empty() {
                self.xhat = per_layer(&widths);
                self.rstd = widths.iter().map(|_| zeros(&[rows])).collect();
            }
        }
        self.recorded = record;
    }
}

fn kernel_activation(a: Activation) -> simd::Activation {
    match a {
        Activation::Silu => simd::Activation::Silu,
        Activation::Relu => simd::Activation::Relu,
    }
}

fn norm_of(net: &C2fNet, l: usize) -> Option<NormTensors<'_>> {
    net.norms.get(l).map(|(gamma, beta)| NormTensors {
        gamma,
        beta,
        eps: LAYER_NORM_EPS,
    })
}

/// Q-values [rows, D, bins] of input rows `x` [rows, in]. With `record`, the workspace keeps
/// what [`backward`] needs. Builds no autograd graph.
pub(super) fn forward(net: &C2fNet, x: &Tensor, ws: &mut Workspace, record: bool) -> Tensor {
    tch::no_grad(|| {
        ws.fit(net, x.size()[0], record);
        let act = kernel_activation(net.activation);
        let mut h = x.shallow_clone();
        for (l, layer) in net.hidden.iter().enumerate() {
            let z = layer.bias.addmm_out(&ws.z[l], &h, &layer.weight.tr());
            let norm = norm_of(net, l);
            let tape = (record && norm.is_some()).then(|| (&ws.xhat[l], &ws.rstd[l]));
            simd::norm_act_forward(&z, norm.as_ref(), act, &ws.a[l], tape);
            h = ws.a[l].shallow_clone();
        }
        let (d, k) = (net.action_dim as i64, net.bins as i64);
        let adv = net
            .head
            .bias
            .addmm_out(&ws.head, &h, &net.head.weight.tr())
            .reshape(&[-1, d, k]);
        match &net.value {
            None => adv,
            Some(v) => {
                let v = v
                    .bias
                    .addmm_out(&ws.value, &h, &v.weight.tr())
                    .reshape(&[-1, d, 1]);
                v + &adv - adv.mean_dim(Some(&[-1i64][..]), true, Kind::Float)
            }
        }
    })
}

/// Gradients of sum(dq * Q) with respect to every parameter of `net`, written into `grads`
/// (the order and shapes of [`C2fNet::parameters`]), after a recording [`forward`] of `x`
/// through `ws`; `dq` is [rows, D, bins].
pub(super) fn backward(
    net: &C2fNet,
    x: &Tensor,
    ws: &mut Workspace,
    dq: &Tensor,
    grads: &[Tensor],
) {
    let per_hidden = if net.norms.is_empty() { 2 } else { 4 };
    let heads = if net.value.is_some() { 4 } else { 2 };
    assert_eq!(
        grads.len(),
        per_hidden * net.hidden.len() + heads,
        "cqn passes: one gradient per parameter"
    );
    assert!(
        ws.recorded,
        "cqn passes: backward needs a recording forward pass through this workspace"
    );
    assert_eq!(
        dq.size()[0],
        ws.rows,
        "cqn passes: dq has the forward pass's rows"
    );
    for (g, p) in grads.iter().zip(net.parameters()) {
        assert_eq!(g.size(), p.size(), "cqn passes: a gradient's shape");
    }
    tch::no_grad(|| {
        let act = kernel_activation(net.activation);
        let last = net.hidden.len() - 1;
        let rows = ws.rows;
        let head_at = per_hidden * net.hidden.len();
        let (d_adv, d_value) = match &net.value {
            None => (dq.reshape(&[rows, -1]), None),
            Some(_) => {
                let mean = dq.mean_dim(Some(&[-1i64][..]), true, Kind::Float);
                let d_v = dq.sum_dim_intlist(Some(&[-1i64][..]), false, Kind::Float);
                ((dq - mean).reshape(&[rows, -1]), Some(d_v))
            }
        };
        let top = &ws.a[last];
        let _ = d_adv.tr().mm_out(&grads[head_at], top);
        let _ = d_adv.sum_intlist_out(&grads[head_at + 1], &[0i64][..], false, Kind::Float);
        let _ = d_adv.mm_out(&ws.da[last], &net.head.weight);
        if let (Some(v), Some(d_v)) = (&net.value, &d_value) {
            let _ = d_v.tr().mm_out(&grads[head_at + 2], top);
            let _ = d_v.sum_intlist_out(&grads[head_at + 3], &[0i64][..], false, Kind::Float);
            let _ = ws.da[last].shallow_clone().addmm_(d_v, &v.weight);
        }
        for l in (0..=last).rev() {
            let at = per_hidden * l;
            let norm = norm_of(net, l);
            let norm_grads = norm.as_ref().map(|n| {
                (
                    n,
                    [&ws.xhat[l], &ws.rstd[l], &grads[at + 2], &grads[at + 3]],
                )
            });
            simd::norm_act_backward(&ws.da[l], &ws.z[l], norm_grads, act, &ws.dz[l]);
            let input = if l == 0 { x } else { &ws.a[l - 1] };
            let _ = ws.dz[l].tr().mm_out(&grads[at], input);
            let _ = ws.dz[l].sum_intlist_out(&grads[at + 1], &[0i64][..], false, Kind::Float);
            if l > 0 {
                let _ = ws.dz[l].mm_out(&ws.da[l - 1], &net.hidden[l].weight);
            }
        }
    });
}

/// Zero-filled f32 buffers of the shapes of `net`'s parameters, for [`backward`].
pub(super) fn gradient_buffers(net: &C2fNet) -> Vec<Tensor> {
    net.parameters().iter().map(|t| zeros(&t.size())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::cqn::config::{CqnConfig, Preset};
    use crate::agent::nn::nets::to_vec;
    use crate::rng::stream;

    /// A SiLU net with LayerNorm and a dueling ReLU net without, every parameter perturbed
    /// (the heads start at zero).
    fn nets() -> Vec<C2fNet> {
        let plain = CqnConfig {
            hidden: vec![7, 5],
            ..CqnConfig::preset(Preset::Cqn)
        };
        let dueling = CqnConfig {
            dueling: true,
            layer_norm: false,
            activation: Activation::Relu,
            ..plain.clone()
        };
        [plain, dueling]
            .iter()
            .enumerate()
            .map(|(i, cfg)| {
                let net = C2fNet::new(6, 3, cfg, &mut stream(4, "passes-test", i as u64));
                tch::no_grad(|| {
                    for (k, p) in net.parameters().iter().enumerate() {
                        let noise = Tensor::randn(&p.size(), tch::kind::FLOAT_CPU);
                        let _ = p.shallow_clone().g_add_(&(noise * (0.1 + 0.01 * k as f64)));
                    }
                });
                net
            })
            .collect()
    }

    fn pass(net: &C2fNet, x: &Tensor, ws: &mut Workspace) -> (Vec<f32>, Vec<Vec<f32>>) {
        let q = to_vec(&forward(net, x, ws, true));
        let dq = Tensor::linspace(-1.0, 1.0, x.size()[0] * 3 * 5, tch::kind::FLOAT_CPU)
            .reshape(&[-1, 3, 5]);
        let grads = gradient_buffers(net);
        backward(net, x, ws, &dq, &grads);
        (q, grads.iter().map(to_vec).collect())
    }

    /// A workspace reused across passes and row counts gives the bits of a fresh one.
    #[test]
    fn reused_workspaces_give_the_bits_of_fresh_ones() {
        tch::manual_seed(0);
        for net in nets() {
            let x = Tensor::randn(&[9, 6], tch::kind::FLOAT_CPU);
            let x4 = x.narrow(0, 0, 4).contiguous();
            let mut ws = Workspace::default();
            for rows in [&x, &x4, &x] {
                let fresh = pass(&net, rows, &mut Workspace::default());
                let reused = pass(&net, rows, &mut ws);
                assert!(fresh.1.iter().flatten().any(|&g| g != 0.0));
                assert_eq!(fresh, reused);
                // A pass that records nothing leaves nothing for a backward pass.
                let _ = forward(&net, rows, &mut ws, false);
                assert!(!ws.recorded);
            }
        }
    }
}
