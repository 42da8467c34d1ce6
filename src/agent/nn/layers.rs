//! Forward and backward passes of a ReLU [`Mlp`] as direct matrix products, without autograd:
//! the learner keeps what the backward needs (each layer's input, the dropout masks, the
//! weights as multiplied) in a [`Tape`] and writes the gradients into buffers it owns.
//!
//! In f32 every layer is `addmm(bias, h, W^T)`, what `linear` runs for a 2-D input, so the
//! forward pass gives the bits autograd's did. In bf16 the layer inputs and weights are rounded
//! to bf16 for the products (oneDNN accumulates in f32 and rounds the product to bf16); biases,
//! activations after the product, gradients handed back and the parameters stay f32.

use super::nets::{Activation, Mlp};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// The number format of the layer products.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    #[default]
    F32,
    /// bf16 inputs and weights, f32 accumulation; f32 master weights and optimizer state.
    Bf16,
}

impl Precision {
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }

    /// `t` in this precision (a shallow handle in f32).
    fn cast(self, t: &Tensor) -> Tensor {
        match self {
            Precision::F32 => t.shallow_clone(),
            Precision::Bf16 => t.to_kind(Kind::BFloat16),
        }
    }
}

/// What the backward pass of one forward pass needs.
#[derive(Debug)]
pub struct Tape {
    /// The input of every layer (the network input, then each hidden activation), in the
    /// product precision.
    inputs: Vec<Tensor>,
    /// The weights as multiplied (bf16 copies in bf16).
    weights: Vec<Tensor>,
    masks: Vec<Option<Tensor>>,
    precision: Precision,
}

/// Buffers of one network's f32 passes at one batch size, reused from step to step so that a
/// step allocates (and page-faults) nothing for them: every layer's output, and for the
/// backward pass the gradient with respect to each hidden activation before and after its
/// ReLU. What a pass returns through a workspace (the output, the [`Tape`]) lives in these
/// buffers: it is valid until the next pass through the same workspace.
#[derive(Debug, Default)]
pub struct Workspace {
    rows: i64,
    outputs: Vec<Tensor>,
    d_inputs: Vec<Tensor>,
    d_pre: Vec<Tensor>,
}

impl Workspace {
    /// Buffers for `rows` rows of `mlp` (reallocated only when the shape changes).
    fn fit(&mut self, mlp: &Mlp, rows: i64) {
        let outs: Vec<i64> = mlp.layers.iter().map(|l| l.weight.size()[0]).collect();
        let fits = self.rows == rows
            && self.outputs.len() == outs.len()
            && self
                .outputs
                .iter()
                .zip(&outs)
                .all(|(t, &o)| t.size()[1] == o);
        if fits {
            return;
        }
        let zeros = |cols: i64| Tensor::zeros(&[rows, cols], (Kind::Float, tch::Device::Cpu));
        self.rows = rows;
        self.outputs = outs.iter().map(|&o| zeros(o)).collect();
        // The input of layer l >= 1 is the output of layer l - 1.
        self.d_inputs = outs[..outs.len() - 1].iter().map(|&o| zeros(o)).collect();
        self.d_pre = outs[..outs.len() - 1].iter().map(|&o| zeros(o)).collect();
    }
}

/// The output of `mlp` for `x` (B x in, f32), pre-activations of hidden layer `l` multiplied
/// by `masks[l]` when present (as [`Mlp::forward_masked`]). With `record`, also the [`Tape`]
/// for [`backward`]. Builds no autograd graph. In f32 with a `work`space, every product is
/// written into its buffers (the same bits as without).
pub fn forward(
    mlp: &Mlp,
    x: &Tensor,
    masks: &[Option<Tensor>],
    precision: Precision,
    record: bool,
    mut work: Option<&mut Workspace>,
) -> (Tensor, Option<Tape>) {
    assert_eq!(
        mlp.activation,
        Activation::Relu,
        "layers: hand-written passes cover ReLU networks"
    );
    tch::no_grad(|| {
        let last = mlp.layers.len() - 1;
        let mut inputs = Vec::new();
        let mut weights = Vec::new();
        let mut h = precision.cast(x);
        let mut out = None;
        if precision != Precision::F32 {
            work = None;
        }
        if let Some(ws) = work.as_deref_mut() {
            ws.fit(mlp, x.size()[0]);
        }
        for (l, layer) in mlp.layers.iter().enumerate() {
            let w = precision.cast(&layer.weight);
            let mut z = match precision {
                Precision::F32 => match work.as_deref() {
                    Some(ws) => layer.bias.addmm_out(&ws.outputs[l], &h, &w.tr()),
                    None => layer.bias.addmm(&h, &w.tr()),
                },
                Precision::Bf16 => {
                    let mut z = h.mm(&w.tr()).to_kind(Kind::Float);
                    z += &layer.bias;
                    z
                }
            };
            if record {
                weights.push(w);
            }
            if l == last {
                if record {
                    inputs.push(h);
                }
                out = Some(z);
                break;
            }
            if let Some(Some(m)) = masks.get(l) {
                z *= m;
            }
            let _ = z.relu_();
            let next = precision.cast(&z);
            if record {
                inputs.push(std::mem::replace(&mut h, next));
            } else {
                h = next;
            }
        }
        let tape = record.then(|| Tape {
            inputs,
            weights,
            masks: masks
                .iter()
                .map(|m| m.as_ref().map(Tensor::shallow_clone))
                .collect(),
            precision,
        });
        (out.expect("an MLP has a layer"), tape)
    })
}

/// Gradients of sum(dout * output) with respect to every parameter of `mlp`, written into
/// `grads` (weight then bias per layer, the shapes of [`Mlp::parameters`], f32). In f32 with
/// a `work`space (the forward pass's, or another of the same shape), the gradients flowing
/// back through the hidden layers use its buffers.
pub fn backward(
    mlp: &Mlp,
    tape: Tape,
    dout: &Tensor,
    grads: &[Tensor],
    mut work: Option<&mut Workspace>,
) {
    assert_eq!(
        grads.len(),
        2 * mlp.layers.len(),
        "layers: one gradient per parameter"
    );
    let p = tape.precision;
    if p != Precision::F32 {
        work = None;
    }
    if let Some(ws) = work.as_deref_mut() {
        ws.fit(mlp, dout.size()[0]);
    }
    tch::no_grad(|| {
        let mut d = dout.shallow_clone();
        for l in (0..mlp.layers.len()).rev() {
            let h = &tape.inputs[l];
            let dp = p.cast(&d);
            // dW = d^T h, db = column sums of d.
            match p {
                Precision::F32 => {
                    let _ = dp.tr().mm_out(&grads[2 * l], h);
                }
                Precision::Bf16 => {
                    let mut g = grads[2 * l].shallow_clone();
                    g.copy_(&dp.tr().mm(h));
                }
            }
            let _ = d.sum_intlist_out(&grads[2 * l + 1], &[0i64][..], false, Kind::Float);
            if l == 0 {
                break;
            }
            // Through the previous layer's ReLU (h = relu(z m)) and its mask.
            let mut dz = match (p, work.as_deref()) {
                (Precision::F32, Some(ws)) => {
                    let dh = dp.mm_out(&ws.d_inputs[l - 1], &tape.weights[l]);
                    h.threshold_backward_grad_input(&ws.d_pre[l - 1], &dh, 0.0)
                }
                (Precision::F32, None) => h.threshold_backward(&dp.mm(&tape.weights[l]), 0.0),
                (Precision::Bf16, _) => dp.mm(&tape.weights[l]).to_kind(Kind::Float) * h.gt(0.0),
            };
            if let Some(Some(m)) = tape.masks.get(l - 1) {
                dz *= m;
            }
            d = dz;
        }
    });
}

/// The f32 CPU tensor of `shape` kept in `slot` (zero-filled when it is made, reallocated only
/// when the shape changes), as a handle: a buffer reused from step to step.
pub fn reused(slot: &mut Option<Tensor>, shape: &[i64]) -> Tensor {
    if slot.as_ref().is_none_or(|t| t.size() != shape) {
        *slot = Some(Tensor::zeros(shape, (Kind::Float, tch::Device::Cpu)));
    }
    slot.as_ref().expect("just filled").shallow_clone()
}

/// Zero-filled f32 buffers of the shapes of `mlp`'s parameters, for [`backward`].
pub fn gradient_buffers(mlp: &Mlp) -> Vec<Tensor> {
    mlp.parameters()
        .iter()
        .map(|t| Tensor::zeros(&t.size(), (Kind::Float, t.device())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::nn::nets::{to_vec, Init};
    use crate::rng::stream;
    use rand::Rng as _;

    /// A 3-layer ReLU net, a batch, inverted-dropout masks and an output weighting.
    fn case() -> (Mlp, Tensor, Vec<Option<Tensor>>, Tensor) {
        let mut rng = stream(11, "layers-test", 0);
        let (b, sizes) = (7usize, [5usize, 9, 6, 4]);
        let mlp = Mlp::new(&sizes, |_| Init::TorchDefault, &mut rng);
        let mut draw = |n: usize, lo: f32, hi: f32| -> Vec<f32> {
            (0..n).map(|_| rng.gen_range(lo..hi)).collect()
        };
        let x = Tensor::of_slice(&draw(b * 5, -1.0, 1.0)).reshape(&[b as i64, 5]);
        let keep: Vec<f32> = draw(b * 9, 0.0, 1.0)
            .iter()
            .map(|&u| if u < 0.3 { 0.0 } else { 1.0 / 0.7 })
            .collect();
        let masks = vec![Some(Tensor::of_slice(&keep).reshape(&[b as i64, 9])), None];
        let dout = Tensor::of_slice(&draw(b * 4, -1.0, 1.0)).reshape(&[b as i64, 4]);
        (mlp, x, masks, dout)
    }

    /// Autograd's gradients of sum(dout * mlp(x)) (the reference).
    fn autograd(mlp: &Mlp, x: &Tensor, masks: &[Option<Tensor>], dout: &Tensor) -> Vec<Vec<f32>> {
        let params = mlp.parameters();
        for p in &params {
            let mut p = p.shallow_clone();
            p.zero_grad();
        }
        (mlp.forward_masked(x, masks) * dout)
            .sum(Kind::Float)
            .backward();
        params.iter().map(|p| to_vec(&p.grad())).collect()
    }

    fn max_error(got: &[Vec<f32>], want: &[Vec<f32>]) -> f64 {
        let scale = want
            .iter()
            .flatten()
            .fold(0f64, |m, &w| m.max(f64::from(w).abs()));
        got.iter()
            .flatten()
            .zip(want.iter().flatten())
            .map(|(&g, &w)| (f64::from(g) - f64::from(w)).abs() / scale)
            .fold(0f64, f64::max)
    }

    #[test]
    fn f32_forward_is_autograds_and_gradients_match_it() {
        let (mlp, x, masks, dout) = case();
        let (out, tape) = forward(&mlp, &x, &masks, Precision::F32, true, None);
        let want_out = tch::no_grad(|| mlp.forward_masked(&x, &masks));
        assert_eq!(to_vec(&out), to_vec(&want_out), "forward bits");
        let grads = gradient_buffers(&mlp);
        backward(&mlp, tape.unwrap(), &dout, &grads, None);
        let got: Vec<Vec<f32>> = grads.iter().map(to_vec).collect();
        let want = autograd(&mlp, &x, &masks, &dout);
        assert!(got.iter().flatten().any(|&g| g != 0.0));
        // Only the summation order of the products may differ.
        let err = max_error(&got, &want);
        assert!(err < 1e-6, "relative gradient error {err}");
    }

    /// Through a workspace, twice in a row (the buffers reused): the bits of the plain passes.
    #[test]
    fn workspace_passes_have_the_bits_of_plain_ones() {
        let (mlp, x, masks, dout) = case();
        let (want_out, tape) = forward(&mlp, &x, &masks, Precision::F32, true, None);
        let want = gradient_buffers(&mlp);
        backward(&mlp, tape.unwrap(), &dout, &want, None);
        let mut ws = Workspace::default();
        for _ in 0..2 {
            let (out, tape) = forward(&mlp, &x, &masks, Precision::F32, true, Some(&mut ws));
            assert_eq!(to_vec(&out), to_vec(&want_out));
            let got = gradient_buffers(&mlp);
            backward(&mlp, tape.unwrap(), &dout, &got, Some(&mut ws));
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(to_vec(g), to_vec(w));
            }
        }
        // Another batch size refits the buffers.
        let x3 = x.narrow(0, 0, 3);
        let (out, _) = forward(&mlp, &x3, &[], Precision::F32, false, Some(&mut ws));
        let (plain, _) = forward(&mlp, &x3, &[], Precision::F32, false, None);
        assert_eq!(out.size(), vec![3, 4]);
        assert_eq!(to_vec(&out), to_vec(&plain));
    }

    #[test]
    fn bf16_gradients_are_close_to_f32s() {
        let (mlp, x, masks, dout) = case();
        let (out, tape) = forward(&mlp, &x, &masks, Precision::Bf16, true, None);
        let want_out = tch::no_grad(|| mlp.forward_masked(&x, &masks));
        assert_eq!(out.kind(), Kind::Float);
        let (o, w) = (to_vec(&out), to_vec(&want_out));
        let err = max_error(&[o], &[w]);
        // bf16 keeps 8 significant bits: a few 2^-8 over three layers.
        assert!(err > 0.0 && err < 0.03, "relative output error {err}");
        let grads = gradient_buffers(&mlp);
        backward(&mlp, tape.unwrap(), &dout, &grads, None);
        let got: Vec<Vec<f32>> = grads.iter().map(to_vec).collect();
        let err = max_error(&got, &autograd(&mlp, &x, &masks, &dout));
        assert!(err > 0.0 && err < 0.03, "relative gradient error {err}");
    }
}
