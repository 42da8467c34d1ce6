//! RMSprop fused with the Polyak target update: one pass over each parameter, its gradient,
//! its state and its target copy (the loop is `simd::rmsprop_polyak`), where
//! [`crate::agent::nn::optim::RmsProp`] makes eight tensor passes and the Polyak update a ninth.
//!
//! The arithmetic is torch.optim.RMSprop's (1.13, centered=False, momentum=0) with the
//! roundings LibTorch gives it on AVX2 and AVX-512 CPUs: the scalars are f32 (alpha, 1 - alpha
//! computed in f64, eps, -lr) and Debian's LibTorch (GCC, floating-point contraction on) fuses
//! the multiply-adds of `addcmul_` and `lerp_` (measured: tests/agent/rbf_fused_optim.rs):
//! v <- fma((1 - alpha) g, g, alpha v); p <- p + ((-lr) g) / (sqrt(v) + eps),
//! as `square_avg.mul_(alpha).addcmul_(grad, grad, value=1 - alpha)`,
//! `avg = square_avg.sqrt().add_(eps)`, `param.addcdiv_(grad, avg, value=-lr)`; then the target
//! t <- fma(tau, p - t, t), `target.lerp_(param, tau)` with tau < 1/2. (The unfused
//! `optim::RmsProp` computes p - lr (g / avg) in separate roundings.) Every kernel path gives
//! the same bits. The checkpoint sections are `optim::RmsProp`'s, so either loads the other's.

use super::config::{OptimizerKind, RbfDqnConfig};
use crate::agent::nn::optim::{load_state, save_state, Adam, ParamGroup};
use crate::agent::simd::{rmsprop_polyak, KernelPath, RmsPropScalars};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use tch::Tensor;

const KIND: &str = "rmsprop";
const STATE: &str = "square_avg";

/// RMSprop over parameter groups (one learning rate each), each step followed in the same
/// pass by the Polyak update of a target copy.
#[derive(Debug)]
pub struct FusedRmsProp {
    /// params[group][param]
    params: Vec<Vec<Tensor>>,
    lrs: Vec<f64>,
    square_avg: Vec<Vec<Tensor>>,
    pub alpha: f64,
    pub eps: f64,
    steps: u64,
}

impl FusedRmsProp {
    /// `groups`: (parameters, learning rate); state starts at zero.
    pub fn new(groups: Vec<(Vec<Tensor>, f64)>, alpha: f64, eps: f64) -> Self {
        let square_avg = groups
            .iter()
            .map(|(ps, _)| ps.iter().map(|p| p.detach().zeros_like()).collect())
            .collect();
        let (params, lrs) = groups.into_iter().unzip();
        FusedRmsProp {
            params,
            lrs,
            square_avg,
            alpha,
            eps,
            steps: 0,
        }
    }

    /// One step from `grads[group][param]` (shaped as the parameters), then, when `targets`
    /// is given (`targets[group][param]`), target <- target + tau (param - target).
    pub fn step_with(&mut self, grads: &[Vec<Tensor>], targets: Option<(&[Vec<Tensor>], f64)>) {
        self.step_with_on(KernelPath::detect(), grads, targets)
    }

    /// [`FusedRmsProp::step_with`] on a given kernel path (for tests; panics when this CPU
    /// cannot run it).
    pub fn step_with_on(
        &mut self,
        path: KernelPath,
        grads: &[Vec<Tensor>],
        targets: Option<(&[Vec<Tensor>], f64)>,
    ) {
        assert_eq!(
            grads.len(),
            self.params.len(),
            "fused rmsprop: one gradient group per group"
        );
        for (gi, ((params, states), lr)) in self
            .params
            .iter()
            .zip(&self.square_avg)
            .zip(&self.lrs)
            .enumerate()
        {
            let scalars = RmsPropScalars {
                alpha: self.alpha as f32,
                one_minus_alpha: (1.0 - self.alpha) as f32,
                eps: self.eps as f32,
                neg_lr: (-lr) as f32,
                tau: targets.map(|(_, tau)| tau as f32),
            };
            assert_eq!(
                grads[gi].len(),
                params.len(),
                "fused rmsprop: one gradient per parameter"
            );
            for (pi, ((p, v), g)) in params.iter().zip(states).zip(&grads[gi]).enumerate() {
                let t = targets.map(|(t, _)| &t[gi][pi]);
                rmsprop_polyak(path, p, g, v, t, scalars);
            }
        }
        self.steps += 1;
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    fn shapes(&self) -> Vec<Vec<Vec<i64>>> {
        self.params
            .iter()
            .map(|g| g.iter().map(Tensor::size).collect())
            .collect()
    }

    fn state_names(&self) -> Vec<(String, Vec<i64>)> {
        let mut names = Vec::new();
        for (gi, group) in self.square_avg.iter().enumerate() {
            for (pi, v) in group.iter().enumerate() {
                names.push((format!("group{gi}/param{pi}/{STATE}"), v.size()));
            }
        }
        names
    }

    /// Writes sections `<name>/state` and `<name>/meta` (as `optim::RmsProp`).
    pub fn save(&self, ck: &mut Checkpoint, name: &str) {
        let tensors: Vec<(String, Tensor)> = self
            .state_names()
            .into_iter()
            .zip(self.square_avg.iter().flatten())
            .map(|((n, _), v)| (n, v.shallow_clone()))
            .collect();
        save_state(ck, name, KIND, self.steps, self.shapes(), &tensors);
    }

    /// Restores what [`FusedRmsProp::save`] (or `optim::RmsProp::save`) wrote; checks every
    /// section before changing anything.
    pub fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        let (steps, saved) = load_state(ck, name, KIND, &self.shapes(), &self.state_names())?;
        for (v, saved) in self.square_avg.iter_mut().flatten().zip(&saved) {
            v.copy_(saved);
        }
        self.steps = steps;
        Ok(())
    }
}

/// RMSprop (fused with the Polyak update) or Adam over both heads.
#[derive(Debug)]
pub(super) enum Optimizer {
    Rmsprop(FusedRmsProp),
    Adam(Adam),
}

impl Optimizer {
    /// `groups`: (parameters, learning rate) per head.
    pub(super) fn new(cfg: &RbfDqnConfig, groups: Vec<(Vec<Tensor>, f64)>) -> Optimizer {
        match cfg.optimizer {
            OptimizerKind::Rmsprop => Optimizer::Rmsprop(FusedRmsProp::new(
                groups,
                cfg.rmsprop_alpha,
                cfg.rmsprop_eps,
            )),
            OptimizerKind::Adam => Optimizer::Adam(Adam::new(
                groups
                    .into_iter()
                    .map(|(p, lr)| ParamGroup::new(p, lr))
                    .collect(),
                0.9,
                0.999,
                cfg.adam_eps,
            )),
        }
    }

    pub(super) fn save(&self, ck: &mut Checkpoint, name: &str) {
        match self {
            Optimizer::Rmsprop(o) => o.save(ck, name),
            Optimizer::Adam(o) => o.save(ck, name),
        }
    }

    /// Fails (changing nothing) when the checkpoint holds the other optimizer.
    pub(super) fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        match self {
            Optimizer::Rmsprop(o) => o.load(ck, name),
            Optimizer::Adam(o) => o.load(ck, name),
        }
    }
}
