//! CQN's action bins and its Q-network.

use super::config::{Activation, BinValues, CqnConfig};
use crate::agent::nn::nets::{Init, Linear};
use crate::rng::Rng;
use tch::Tensor;

/// The bin arithmetic of one dimension, in f32 (the same operations as the batched tensors).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bins {
    pub levels: usize,
    pub bins: usize,
    pub values: BinValues,
}

impl Bins {
    /// The interval of bin `idx` of [low, high], clipped to [-1, 1].
    pub fn zoom(&self, low: f32, high: f32, idx: usize) -> (f32, f32) {
        let slice = (high - low) / self.bins as f32;
        let start = low + slice * idx as f32;
        (start.max(-1.0), (start + slice).min(1.0))
    }

    /// Calls `f(level, bin, centre of the interval picked from)` for each level of the value
    /// `a` in [-1, 1], coarsest first.
    pub fn visit(&self, a: f32, mut f: impl FnMut(usize, usize, f32)) {
        let top = (self.bins - 1) as f32;
        if self.values == BinValues::Grid {
            f(
                0,
                ((a + 1.0) * top / 2.0).round().clamp(0.0, top) as usize,
                0.0,
            );
            return;
        }
        let (mut low, mut high) = (-1.0f32, 1.0f32);
        for level in 0..self.levels {
            let slice = (high - low) / self.bins as f32;
            let idx = ((a - low) / slice).floor().clamp(0.0, top) as usize;
            f(level, idx, (low + high) / 2.0);
            (low, high) = self.zoom(low, high, idx);
        }
    }

    /// Bin indices, one per level, of the value `a` in [-1, 1].
    pub fn encode(&self, a: f32) -> Vec<usize> {
        let mut idx = Vec::with_capacity(self.levels);
        self.visit(a, |_, i, _| idx.push(i));
        idx
    }

    /// The action value of bin indices `idx` (one per level).
    pub fn decode(&self, idx: &[usize]) -> f32 {
        if self.values == BinValues::Grid {
            return -1.0 + 2.0 * idx[0] as f32 / (self.bins - 1) as f32;
        }
        let (mut low, mut high) = (-1.0f32, 1.0f32);
        for &i in idx {
            (low, high) = self.zoom(low, high, i);
        }
        (low + high) / 2.0
    }

    /// `a` moved to the value of its bin.
    pub fn snap(&self, a: f32) -> f32 {
        self.decode(&self.encode(a.clamp(-1.0, 1.0)))
    }
}

/// The Q-network: hidden layers (LayerNorm, activation), a head of D x bins values and, when
/// dueling, a value head of D.
#[derive(Debug)]
pub(super) struct C2fNet {
    pub(super) hidden: Vec<Linear>,
    /// (weight, bias) of the LayerNorm after each hidden layer, when used.
    pub(super) norms: Vec<(Tensor, Tensor)>,
    pub(super) head: Linear,
    pub(super) value: Option<Linear>,
    pub(super) activation: Activation,
    pub(super) action_dim: usize,
    pub(super) bins: usize,
}

impl C2fNet {
    pub(super) fn new(input: usize, action_dim: usize, cfg: &CqnConfig, rng: &mut Rng) -> C2fNet {
        let mut hidden = Vec::new();
        let mut norms = Vec::new();
        let mut width = input;
        for &h in &cfg.hidden {
            hidden.push(Linear::new(width, h, Init::Orthogonal { gain: 1.0 }, rng));
            if cfg.layer_norm {
                norms.push((
                    Tensor::ones(&[h as i64], tch::kind::FLOAT_CPU).set_requires_grad(true),
                    Tensor::zeros(&[h as i64], tch::kind::FLOAT_CPU).set_requires_grad(true),
                ));
            }
            width = h;
        }
        let zero = Init::Uniform {
            weight: 0.0,
            bias: 0.0,
        };
        C2fNet {
            hidden,
            norms,
            head: Linear::new(width, action_dim * cfg.bins, zero, rng),
            value: cfg
                .dueling
                .then(|| Linear::new(width, action_dim, zero, rng)),
            activation: cfg.activation,
            action_dim,
            bins: cfg.bins,
        }
    }

    pub(super) fn named_parameters(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut p = Vec::new();
        for (l, layer) in self.hidden.iter().enumerate() {
            p.push((format!("{prefix}/{l}/weight"), layer.weight.shallow_clone()));
            p.push((format!("{prefix}/{l}/bias"), layer.bias.shallow_clone()));
            if let Some((w, b)) = self.norms.get(l) {
                p.push((format!("{prefix}/norm{l}/weight"), w.shallow_clone()));
                p.push((format!("{prefix}/norm{l}/bias"), b.shallow_clone()));
            }
        }
        p.push((
            format!("{prefix}/head/weight"),
            self.head.weight.shallow_clone(),
        ));
        p.push((
            format!("{prefix}/head/bias"),
            self.head.bias.shallow_clone(),
        ));
        if let Some(v) = &self.value {
            p.push((format!("{prefix}/value/weight"), v.weight.shallow_clone()));
            p.push((format!("{prefix}/value/bias"), v.bias.shallow_clone()));
        }
        p
    }

    pub(super) fn parameters(&self) -> Vec<Tensor> {
        self.named_parameters("")
            .into_iter()
            .map(|(_, t)| t)
            .collect()
    }

    pub(super) fn frozen_copy(&self) -> C2fNet {
        let copy = |l: &Linear| Linear {
            weight: l.weight.detach().copy(),
            bias: l.bias.detach().copy(),
        };
        C2fNet {
            hidden: self.hidden.iter().map(copy).collect(),
            norms: self
                .norms
                .iter()
                .map(|(w, b)| (w.detach().copy(), b.detach().copy()))
                .collect(),
            head: copy(&self.head),
            value: self.value.as_ref().map(copy),
            activation: self.activation,
            action_dim: self.action_dim,
            bins: self.bins,
        }
    }

    pub(super) fn numel(&self) -> usize {
        self.parameters().iter().map(Tensor::numel).sum()
    }

    /// Multiply-adds of the linear layers for one input row.
    pub(super) fn row_macs(&self) -> f64 {
        let mut m: usize = self.hidden.iter().map(|l| l.in_dim() * l.out_dim()).sum();
        m += self.head.in_dim() * self.head.out_dim();
        if let Some(v) = &self.value {
            m += v.in_dim() * v.out_dim();
        }
        m as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_inverts_decode_on_every_cell() {
        let b = Bins {
            levels: 3,
            bins: 5,
            values: BinValues::Intervals,
        };
        for i in 0..5 {
            for j in 0..5 {
                for k in 0..5 {
                    let a = b.decode(&[i, j, k]);
                    assert_eq!(b.encode(a), vec![i, j, k]);
                    assert_eq!(b.snap(a).to_bits(), a.to_bits());
                }
            }
        }
        let g = Bins {
            levels: 1,
            bins: 2,
            values: BinValues::Grid,
        };
        assert_eq!((g.decode(&[0]), g.decode(&[1])), (-1.0, 1.0));
        assert_eq!((g.snap(-0.2), g.snap(0.2)), (-1.0, 1.0));
    }
}
