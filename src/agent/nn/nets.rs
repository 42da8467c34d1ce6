//! Multilayer perceptrons on plain tensors, initialised from our own [`Rng`] (never torch's),
//! and the hard and Polyak target updates.
//!
//! Weights are stored as PyTorch does (out x in), so fan-in and the init schemes read the same.
//! Values are drawn layer by layer, weight (row-major) then bias.

use crate::agent::simd;
use crate::rng::Rng;
use rand::Rng as _;
use tch::{Kind, Tensor};

/// How a linear layer is initialised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    /// PyTorch's `nn.Linear` default: kaiming-uniform with a = sqrt(5) for the weight, i.e.
    /// U(-1/sqrt(fan_in), 1/sqrt(fan_in)), and the same range for the bias.
    TorchDefault,
    /// Xavier (Glorot) uniform weight, U(-sqrt(6/(fan_in+fan_out)), +..), zero bias.
    XavierUniformZeroBias,
    /// Weight U(-w, w), bias U(-b, b).
    Uniform { weight: f64, bias: f64 },
    /// Orthogonal weight times `gain` (as `torch.nn.init.orthogonal_`: QR of a standard normal
    /// matrix, signs fixed by the diagonal of R), zero bias.
    Orthogonal { gain: f64 },
}

/// The nonlinearity between the layers of an [`Mlp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    Relu,
    Tanh,
}

impl Activation {
    pub fn apply(self, x: &Tensor) -> Tensor {
        match self {
            Activation::Relu => x.relu(),
            Activation::Tanh => x.tanh(),
        }
    }
}

/// `n` values from U(-bound, bound) (all zero for bound 0).
fn uniform(rng: &mut Rng, n: usize, bound: f64) -> Vec<f32> {
    if bound == 0.0 {
        return vec![0.0; n];
    }
    let b = bound as f32;
    (0..n).map(|_| rng.gen_range(-b..b)).collect()
}

/// y = x W^T + b.
#[derive(Debug)]
pub struct Linear {
    /// out x in
    pub weight: Tensor,
    /// out
    pub bias: Tensor,
}

impl Linear {
    /// A layer whose parameters track gradients.
    pub fn new(in_dim: usize, out_dim: usize, init: Init, rng: &mut Rng) -> Linear {
        assert!(
            in_dim >= 1 && out_dim >= 1,
            "linear layer sizes must be >= 1"
        );
        let uniform_bounds = |weight: f64, bias: f64, rng: &mut Rng| {
            (
                uniform(rng, in_dim * out_dim, weight),
                uniform(rng, out_dim, bias),
            )
        };
        let (w, b) = match init {
            Init::TorchDefault => {
                let b = 1.0 / (in_dim as f64).sqrt();
                uniform_bounds(b, b, rng)
            }
            Init::XavierUniformZeroBias => {
                uniform_bounds((6.0 / (in_dim + out_dim) as f64).sqrt(), 0.0, rng)
            }
            Init::Uniform { weight, bias } => uniform_bounds(weight, bias, rng),
            Init::Orthogonal { gain } => {
                (orthogonal(rng, out_dim, in_dim, gain), vec![0.0; out_dim])
            }
        };
        Linear {
            weight: Tensor::of_slice(&w)
                .reshape(&[out_dim as i64, in_dim as i64])
                .set_requires_grad(true),
            bias: Tensor::of_slice(&b).set_requires_grad(true),
        }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.linear(&self.weight, Some(&self.bias))
    }

    pub fn in_dim(&self) -> usize {
        self.weight.size()[1] as usize
    }

    pub fn out_dim(&self) -> usize {
        self.weight.size()[0] as usize
    }
}

/// Linear layers with an activation (ReLU unless built otherwise) between them, none after
/// the last.
#[derive(Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub activation: Activation,
}

impl Mlp {
    /// Layers `sizes[0] -> sizes[1] -> ...` with ReLU; `init(l)` gives the scheme of layer `l`.
    pub fn new(sizes: &[usize], init: impl Fn(usize) -> Init, rng: &mut Rng) -> Mlp {
        Mlp::with_activation(sizes, Activation::Relu, init, rng)
    }

    /// As [`Mlp::new`] with another activation between the layers.
    pub fn with_activation(
        sizes: &[usize],
        activation: Activation,
        init: impl Fn(usize) -> Init,
        rng: &mut Rng,
    ) -> Mlp {
        assert!(sizes.len() >= 2, "an MLP needs an input and an output size");
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(l, io)| Linear::new(io[0], io[1], init(l), rng))
            .collect();
        Mlp { layers, activation }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.forward_masked(x, &[])
    }

    /// Forward pass where the pre-activation of hidden layer `l` is multiplied by `masks[l]`
    /// when present (dropout: mask entries 0 or 1/(1-p)), before the activation.
    pub fn forward_masked(&self, x: &Tensor, masks: &[Option<Tensor>]) -> Tensor {
        let mut h = self.layers[0].forward(x);
        for (l, layer) in self.layers.iter().enumerate().skip(1) {
            if let Some(Some(m)) = masks.get(l - 1) {
                h *= m;
            }
            h = layer.forward(&self.activation.apply(&h));
        }
        h
    }

    /// Output width of every hidden layer.
    pub fn hidden_sizes(&self) -> Vec<usize> {
        self.layers[..self.layers.len() - 1]
            .iter()
            .map(Linear::out_dim)
            .collect()
    }

    /// The parameters (shallow handles sharing storage), weight then bias per layer.
    pub fn parameters(&self) -> Vec<Tensor> {
        self.layers
            .iter()
            .flat_map(|l| [l.weight.shallow_clone(), l.bias.shallow_clone()])
            .collect()
    }

    /// `(name, tensor)` pairs: `<prefix>/<layer>/weight`, `<prefix>/<layer>/bias`.
    pub fn named_parameters(&self, prefix: &str) -> Vec<(String, Tensor)> {
        self.layers
            .iter()
            .enumerate()
            .flat_map(|(l, layer)| {
                [
                    (format!("{prefix}/{l}/weight"), layer.weight.shallow_clone()),
                    (format!("{prefix}/{l}/bias"), layer.bias.shallow_clone()),
                ]
            })
            .collect()
    }

    /// A copy that tracks no gradients (a target network).
    pub fn frozen_copy(&self) -> Mlp {
        let layers = self
            .layers
            .iter()
            .map(|l| Linear {
                weight: l.weight.detach().copy(),
                bias: l.bias.detach().copy(),
            })
            .collect();
        Mlp {
            layers,
            activation: self.activation,
        }
    }

    /// Number of scalar parameters.
    pub fn numel(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weight.numel() + l.bias.numel())
            .sum()
    }

    /// Multiply-adds of one forward pass for `batch` inputs.
    pub fn forward_macs(&self, batch: usize) -> u64 {
        self.layers
            .iter()
            .map(|l| (batch * l.in_dim() * l.out_dim()) as u64)
            .sum()
    }
}

/// Moves the parameters of `mlps` (in order; weight then bias per layer) into one flat f32
/// tensor and returns it: every weight and bias becomes a view of it with the same values,
/// tracking gradients if it did. One elementwise pass over the flat tensor then updates them
/// all (optimizer step, Polyak average) where one pass per tensor was needed before.
pub fn flatten_parameters(mlps: &mut [&mut Mlp]) -> Tensor {
    let flat = tch::no_grad(|| {
        let pieces: Vec<Tensor> = mlps
            .iter()
            .flat_map(|m| m.parameters())
            .map(|p| p.detach().reshape(&[-1]))
            .collect();
        Tensor::cat(&pieces, 0)
    });
    let mut offset = 0i64;
    for mlp in mlps.iter_mut() {
        for layer in &mut mlp.layers {
            for t in [&mut layer.weight, &mut layer.bias] {
                let len = t.numel() as i64;
                let view = flat.narrow(0, offset, len).view(t.size().as_slice());
                *t = if t.requires_grad() {
                    view.set_requires_grad(true)
                } else {
                    view
                };
                offset += len;
            }
        }
    }
    flat
}

/// Polyak averaging of flat parameter tensors ([`flatten_parameters`]): the same elementwise
/// update as [`polyak_update`], in one pass over all of them.
pub fn polyak_update_flat(target: &Tensor, source: &Tensor, tau: f64) {
    polyak_tensor(target, source, tau);
}

/// target <- target + tau (source - target) in one pass: `lerp_`'s bits, through the SIMD
/// pass where it has them ([`simd::polyak`]).
pub fn polyak_tensor(target: &Tensor, source: &Tensor, tau: f64) {
    let plain = simd::is_plain_f32(target) && simd::is_plain_f32(source);
    if !(plain && simd::polyak(target, source, tau as f32)) {
        tch::no_grad(|| {
            let _ = target.shallow_clone().lerp_(source, tau);
        });
    }
}

/// Copies every parameter of `source` into `target` (same architecture).
pub fn hard_update(target: &Mlp, source: &Mlp) {
    tch::no_grad(|| {
        for (mut t, s) in target.parameters().into_iter().zip(source.parameters()) {
            t.copy_(&s);
        }
    });
}

/// Polyak averaging, target <- target + tau (source - target), elementwise in f32 with
/// `lerp_`'s bits: one in-place pass per tensor.
pub fn polyak_update(target: &Mlp, source: &Mlp, tau: f64) {
    for (t, s) in target.parameters().iter().zip(source.parameters()) {
        polyak_tensor(t, &s, tau);
    }
}

/// A `rows x cols` matrix (row-major) with orthonormal rows or columns (whichever are fewer),
/// times `gain`, drawn from `rng` as `torch.nn.init.orthogonal_` does from torch's generator.
pub fn orthogonal(rng: &mut Rng, rows: usize, cols: usize, gain: f64) -> Vec<f32> {
    // QR of the tall orientation; the signs of R's diagonal make the result unique.
    let (m, n) = if rows < cols {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let z: Vec<f64> = (0..m * n)
        .map(|_| super::gaussian::standard_normal(rng))
        .collect();
    let a = nalgebra::DMatrix::from_row_slice(m, n, &z);
    let qr = a.qr();
    let (mut q, r) = (qr.q(), qr.r());
    for j in 0..n {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let q = if rows < cols { q.transpose() } else { q };
    let mut out = Vec::with_capacity(rows * cols);
    for i in 0..rows {
        for j in 0..cols {
            out.push((gain * q[(i, j)]) as f32);
        }
    }
    out
}

/// The values of an f32 tensor, row-major.
pub fn to_vec(t: &Tensor) -> Vec<f32> {
    let t = t.detach().to_kind(Kind::Float).contiguous();
    let mut out = vec![0f32; t.numel()];
    t.copy_data(&mut out, t.numel());
    out
}

/// Copies of named tensors' values, for comparisons.
pub fn named_values(named: Vec<(String, Tensor)>) -> Vec<(String, Vec<f32>)> {
    named.into_iter().map(|(n, t)| (n, to_vec(&t))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn init_ranges_follow_the_schemes() {
        let mut rng = stream(1, "nets-test", 0);
        let l = Linear::new(64, 32, Init::TorchDefault, &mut rng);
        let w = to_vec(&l.weight);
        let b = to_vec(&l.bias);
        let bound = 1.0 / 8.0;
        assert!(w.iter().chain(&b).all(|x| x.abs() <= bound));
        assert!(w.iter().any(|x| x.abs() > 0.9 * bound));
        let x = Linear::new(64, 32, Init::XavierUniformZeroBias, &mut rng);
        let xb = (6.0f32 / 96.0).sqrt();
        assert!(to_vec(&x.weight).iter().all(|v| v.abs() <= xb));
        assert!(to_vec(&x.bias).iter().all(|&v| v == 0.0));
        let u = Linear::new(
            4,
            300,
            Init::Uniform {
                weight: 0.1,
                bias: 1.0,
            },
            &mut rng,
        );
        assert!(to_vec(&u.weight).iter().all(|v| v.abs() <= 0.1));
        let ub = to_vec(&u.bias);
        assert!(ub.iter().all(|v| v.abs() <= 1.0) && ub.iter().any(|v| v.abs() > 0.9));
    }

    #[test]
    fn same_stream_same_parameters() {
        let a = Mlp::new(&[3, 5, 2], |_| Init::TorchDefault, &mut stream(4, "n", 0));
        let b = Mlp::new(&[3, 5, 2], |_| Init::TorchDefault, &mut stream(4, "n", 0));
        let c = Mlp::new(&[3, 5, 2], |_| Init::TorchDefault, &mut stream(5, "n", 0));
        for ((pa, pb), pc) in a
            .parameters()
            .iter()
            .zip(b.parameters())
            .zip(c.parameters())
        {
            assert_eq!(to_vec(pa), to_vec(&pb));
            assert_ne!(to_vec(pa), to_vec(&pc));
        }
        assert_eq!(a.numel(), 3 * 5 + 5 + 5 * 2 + 2);
        assert_eq!(a.forward_macs(10), 10 * (15 + 10));
    }
}
