//! RMSprop and Adam with PyTorch's update rules (torch.optim, 1.13, defaults: no weight decay,
//! no momentum, not centred, no amsgrad), with parameter groups and state that goes into a
//! checkpoint: tch 0.10's optimizers keep their state out of reach, and exact resume needs it.
//!
//! RMSprop: v <- alpha v + (1 - alpha) g^2; p <- p - lr g / (sqrt(v) + eps).
//! Adam: t <- t + 1; m <- b1 m + (1 - b1) g; v <- b2 v + (1 - b2) g^2;
//!       p <- p - (lr / (1 - b1^t)) m / (sqrt(v) / sqrt(1 - b2^t) + eps).
//! Parameters without a gradient are skipped, as PyTorch does.

use crate::agent::simd::{adam_flat, adam_tensor, is_plain_f32, AdamScalars, AdamTensorScalars};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// Parameters that share a learning rate.
#[derive(Debug)]
pub struct ParamGroup {
    pub params: Vec<Tensor>,
    pub lr: f64,
}

impl ParamGroup {
    pub fn new(params: Vec<Tensor>, lr: f64) -> Self {
        ParamGroup { params, lr }
    }
}

/// Scalars saved beside the state tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Meta {
    kind: String,
    steps: u64,
    /// Parameter shapes per group, checked on load.
    shapes: Vec<Vec<Vec<i64>>>,
}

/// Writes an optimizer's checkpoint sections: `<name>/state` (the named state tensors) and
/// `<name>/meta` (its kind, step count and parameter shapes).
pub(crate) fn save_state(
    ck: &mut Checkpoint,
    name: &str,
    kind: &str,
    steps: u64,
    shapes: Vec<Vec<Vec<i64>>>,
    tensors: &[(String, Tensor)],
) {
    ck.put_tensors(&format!("{name}/state"), tensors);
    ck.put_json(
        &format!("{name}/meta"),
        &Meta {
            kind: kind.to_string(),
            steps,
            shapes,
        },
    );
}

/// Reads what [`save_state`] wrote and checks it against this optimizer (its kind, parameter
/// shapes and the (name, shape) of every state tensor, in order) before anything changes:
/// (step count, the saved state tensors in order).
pub(crate) fn load_state(
    ck: &Checkpoint,
    name: &str,
    kind: &str,
    shapes: &[Vec<Vec<i64>>],
    expected: &[(String, Vec<i64>)],
) -> Result<(u64, Vec<Tensor>), CheckpointError> {
    let meta_name = format!("{name}/meta");
    let err = |section: &str, reason: String| CheckpointError::Section {
        section: section.to_string(),
        reason,
    };
    let meta: Meta = ck.get_json(&meta_name)?;
    if meta.kind != kind {
        return Err(err(
            &meta_name,
            format!("holds {} state, this optimizer is {kind}", meta.kind),
        ));
    }
    if meta.shapes != shapes {
        return Err(err(
            &meta_name,
            format!(
                "parameter shapes {:?} do not match this model's {shapes:?}",
                meta.shapes
            ),
        ));
    }
    let state_name = format!("{name}/state");
    let tensors = ck.get_tensors(&state_name)?;
    if tensors.len() != expected.len() {
        return Err(err(
            &state_name,
            format!(
                "{} state tensors, expected {}",
                tensors.len(),
                expected.len()
            ),
        ));
    }
    for ((name, saved), (want, shape)) in tensors.iter().zip(expected) {
        if name != want || &saved.size() != shape {
            return Err(err(
                &state_name,
                format!(
                    "found {name} {:?} where {want} {shape:?} was expected",
                    saved.size()
                ),
            ));
        }
    }
    Ok((meta.steps, tensors.into_iter().map(|(_, t)| t).collect()))
}

/// What both optimizers share: groups, one or two state tensors per parameter, a step count.
#[derive(Debug)]
struct Core {
    kind: &'static str,
    groups: Vec<ParamGroup>,
    /// state[g][p][s]
    state: Vec<Vec<Vec<Tensor>>>,
    state_names: &'static [&'static str],
    /// One work tensor per parameter, so that a step allocates nothing (not saved).
    scratch: Vec<Vec<Tensor>>,
    steps: u64,
}

impl Core {
    fn new(
        kind: &'static str,
        groups: Vec<ParamGroup>,
        state_names: &'static [&'static str],
    ) -> Self {
        let state = groups
            .iter()
            .map(|g| {
                g.params
                    .iter()
                    .map(|p| {
                        state_names
                            .iter()
                            .map(|_| p.detach().zeros_like())
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let scratch = groups
            .iter()
            .map(|g| g.params.iter().map(|p| p.detach().zeros_like()).collect())
            .collect();
        Core {
            kind,
            groups,
            state,
            state_names,
            scratch,
            steps: 0,
        }
    }

    fn zero_grad(&mut self) {
        for g in &mut self.groups {
            for p in &mut g.params {
                p.zero_grad();
            }
        }
    }

    /// The gradients the parameters hold (undefined where none).
    fn held_grads(&self) -> Vec<Vec<Tensor>> {
        self.groups
            .iter()
            .map(|g| g.params.iter().map(Tensor::grad).collect())
            .collect()
    }

    fn shapes(&self) -> Vec<Vec<Vec<i64>>> {
        self.groups
            .iter()
            .map(|g| g.params.iter().map(Tensor::size).collect())
            .collect()
    }

    /// (name, state tensor) in checkpoint order: group, parameter, state.
    fn named_state(&self) -> Vec<(String, &Tensor)> {
        let mut named = Vec::new();
        for (gi, group) in self.state.iter().enumerate() {
            for (pi, states) in group.iter().enumerate() {
                for (s, t) in self.state_names.iter().zip(states) {
                    named.push((format!("group{gi}/param{pi}/{s}"), t));
                }
            }
        }
        named
    }

    fn save(&self, ck: &mut Checkpoint, name: &str) {
        let tensors: Vec<_> = self
            .named_state()
            .into_iter()
            .map(|(n, t)| (n, t.shallow_clone()))
            .collect();
        save_state(ck, name, self.kind, self.steps, self.shapes(), &tensors);
    }

    fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        let expected: Vec<_> = self
            .named_state()
            .into_iter()
            .map(|(n, t)| (n, t.size()))
            .collect();
        let (steps, saved) = load_state(ck, name, self.kind, &self.shapes(), &expected)?;
        for (t, saved) in self.state.iter_mut().flatten().flatten().zip(&saved) {
            t.copy_(saved);
        }
        self.steps = steps;
        Ok(())
    }
}

/// RMSprop as torch.optim.RMSprop (centered=False, momentum=0, weight_decay=0).
#[derive(Debug)]
pub struct RmsProp {
    core: Core,
    pub alpha: f64,
    pub eps: f64,
}

impl RmsProp {
    pub fn new(groups: Vec<ParamGroup>, alpha: f64, eps: f64) -> Self {
        RmsProp {
            core: Core::new("rmsprop", groups, &["square_avg"]),
            alpha,
            eps,
        }
    }

    pub fn zero_grad(&mut self) {
        self.core.zero_grad();
    }

    /// One update from the gradients the parameters hold.
    pub fn step(&mut self) {
        let grads = self.core.held_grads();
        self.step_with(&grads);
    }

    /// One update from `grads[group][param]` (shaped as the parameters; undefined = skip).
    pub fn step_with(&mut self, grads: &[Vec<Tensor>]) {
        let (alpha, eps) = (self.alpha, self.eps);
        let core = &mut self.core;
        tch::no_grad(|| {
            for (((group, states), scratch), group_grads) in core
                .groups
                .iter_mut()
                .zip(&mut core.state)
                .zip(&core.scratch)
                .zip(grads)
            {
                let lr = group.lr;
                for (((p, st), tmp), g) in group
                    .params
                    .iter_mut()
                    .zip(states.iter_mut())
                    .zip(scratch)
                    .zip(group_grads)
                {
                    if !g.defined() {
                        continue;
                    }
                    let mut tmp = tmp.shallow_clone();
                    let v = &mut st[0];
                    // v <- alpha v + ((1 - alpha) g) g
                    let _ = v.g_mul_scalar_(alpha);
                    let _ = g.mul_scalar_out(&tmp, 1.0 - alpha);
                    let _ = v.addcmul_(&tmp, g);
                    // p <- p - lr (g / (sqrt(v) + eps))
                    let _ = v.sqrt_out(&tmp);
                    let _ = tmp.g_add_scalar_(eps);
                    let _ = g.div_out(&tmp, &tmp);
                    let _ = tmp.g_mul_scalar_(lr);
                    let _ = p.g_sub_(&tmp);
                }
            }
        });
        self.core.steps += 1;
    }

    pub fn steps(&self) -> u64 {
        self.core.steps
    }

    pub fn groups(&self) -> &[ParamGroup] {
        &self.core.groups
    }

    /// Writes sections `<name>/state` and `<name>/meta`.
    pub fn save(&self, ck: &mut Checkpoint, name: &str) {
        self.core.save(ck, name);
    }

    pub fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        self.core.load(ck, name)
    }
}

/// Adam as torch.optim.Adam (amsgrad=False, weight_decay=0).
#[derive(Debug)]
pub struct Adam {
    core: Core,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Set by [`Adam::over_flat`]: the parameters are consecutive views of one tensor.
    flat: Option<Flat>,
}

/// The flat parameter tensor (updated in place) and the moments as host vectors (mirrored into
/// the per-parameter state tensors only for a checkpoint).
#[derive(Debug)]
struct Flat {
    params: Tensor,
    /// exp_avg and exp_avg_sq, flat, whose views are `core.state`.
    m_tensor: Tensor,
    v_tensor: Tensor,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    pub fn new(groups: Vec<ParamGroup>, beta1: f64, beta2: f64, eps: f64) -> Self {
        Adam {
            core: Core::new("adam", groups, &["exp_avg", "exp_avg_sq"]),
            beta1,
            beta2,
            eps,
            flat: None,
        }
    }

    /// Adam over `params`, which must be the consecutive views of `flat` that
    /// [`super::nets::flatten_parameters`] made, in its order: one group, and a step is one
    /// pass of each elementwise operation over all parameters (the same arithmetic per
    /// element as [`Adam::new`]'s per-tensor passes). Saved state has [`Adam::new`]'s layout.
    pub fn over_flat(
        flat: &Tensor,
        params: Vec<Tensor>,
        lr: f64,
        b1: f64,
        b2: f64,
        eps: f64,
    ) -> Self {
        let n: usize = params.iter().map(Tensor::numel).sum();
        assert_eq!(
            n,
            flat.numel(),
            "adam: the parameters must tile the flat tensor"
        );
        let m = flat.detach().zeros_like();
        let v = flat.detach().zeros_like();
        let views = |t: &Tensor| -> Vec<Tensor> {
            let mut offset = 0i64;
            params
                .iter()
                .map(|p| {
                    let len = p.numel() as i64;
                    let view = t.narrow(0, offset, len).view(p.size().as_slice());
                    offset += len;
                    view
                })
                .collect()
        };
        let mut core = Core::new(
            "adam",
            vec![ParamGroup::new(Vec::new(), lr)],
            &["exp_avg", "exp_avg_sq"],
        );
        core.state = vec![views(&m)
            .into_iter()
            .zip(views(&v))
            .map(|(m, v)| vec![m, v])
            .collect()];
        core.scratch = vec![Vec::new()];
        core.groups[0].params = params;
        Adam {
            core,
            beta1: b1,
            beta2: b2,
            eps,
            flat: Some(Flat {
                params: flat.shallow_clone(),
                m_tensor: m,
                v_tensor: v,
                m: vec![0.0; n],
                v: vec![0.0; n],
            }),
        }
    }

    pub fn zero_grad(&mut self) {
        self.core.zero_grad();
    }

    /// One update from the gradients the parameters hold.
    pub fn step(&mut self) {
        let grads = self.core.held_grads();
        self.step_with(&grads);
    }

    /// One update from `grads[group][param]` (shaped as the parameters; undefined = skip).
    pub fn step_with(&mut self, grads: &[Vec<Tensor>]) {
        self.step_decayed(grads, 0.0)
    }

    /// [`Adam::step_with`] after AdamW's decay p <- p (1 - lr wd) of every parameter with a
    /// gradient (none for `wd` 0).
    fn step_decayed(&mut self, grads: &[Vec<Tensor>], wd: f64) {
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let t = (self.core.steps + 1) as i32;
        let bias1 = 1.0 - b1.powi(t);
        let bias2_sqrt = (1.0 - b2.powi(t)).sqrt();
        if let Some(flat) = &mut self.flat {
            assert_eq!(wd, 0.0, "adam over a flat tensor has no weight decay");
            assert!(
                grads.len() == 1 && grads[0].iter().all(Tensor::defined),
                "adam over a flat tensor: every parameter needs a gradient"
            );
            let step_size = self.core.groups[0].lr / bias1;
            let grads: Vec<Tensor> = grads[0].iter().map(Tensor::contiguous).collect();
            adam_flat(
                &flat.params,
                &grads,
                &mut flat.m,
                &mut flat.v,
                AdamScalars::new(b1, b2, eps, step_size, bias2_sqrt),
            );
            self.core.steps += 1;
            return;
        }
        let core = &mut self.core;
        tch::no_grad(|| {
            for (((group, states), scratch), group_grads) in core
                .groups
                .iter_mut()
                .zip(&mut core.state)
                .zip(&core.scratch)
                .zip(grads)
            {
                let step_size = group.lr / bias1;
                let keep = 1.0 - group.lr * wd;
                let fused = AdamTensorScalars {
                    adam: AdamScalars::new(b1, b2, eps, step_size, bias2_sqrt),
                    keep: (wd != 0.0).then_some(keep as f32),
                };
                for (((p, st), tmp), g) in group
                    .params
                    .iter_mut()
                    .zip(states.iter_mut())
                    .zip(scratch)
                    .zip(group_grads)
                {
                    if !g.defined() {
                        continue;
                    }
                    let (m, v) = st.split_at_mut(1);
                    let (m, v) = (&mut m[0], &mut v[0]);
                    if [&*p, g, &*m, &*v].into_iter().all(is_plain_f32) {
                        // The operations below in one pass, with their bits.
                        adam_tensor(p, g, m, v, fused);
                        continue;
                    }
                    if wd != 0.0 {
                        let _ = p.g_mul_scalar_(keep);
                    }
                    let mut tmp = tmp.shallow_clone();
                    // m <- b1 m + (1 - b1) g
                    let _ = m.g_mul_scalar_(b1);
                    let _ = g.mul_scalar_out(&tmp, 1.0 - b1);
                    let _ = m.g_add_(&tmp);
                    // v <- b2 v + ((1 - b2) g) g
                    let _ = v.g_mul_scalar_(b2);
                    let _ = g.mul_scalar_out(&tmp, 1.0 - b2);
                    let _ = v.addcmul_(&tmp, g);
                    // p <- p - step_size (m / (sqrt(v) / sqrt(1 - b2^t) + eps))
                    let _ = v.sqrt_out(&tmp);
                    let _ = tmp.g_div_scalar_(bias2_sqrt);
                    let _ = tmp.g_add_scalar_(eps);
                    let _ = m.div_out(&tmp, &tmp);
                    let _ = tmp.g_mul_scalar_(step_size);
                    let _ = p.g_sub_(&tmp);
                }
            }
        });
        self.core.steps += 1;
    }

    pub fn steps(&self) -> u64 {
        self.core.steps
    }

    pub fn groups(&self) -> &[ParamGroup] {
        &self.core.groups
    }

    pub fn save(&self, ck: &mut Checkpoint, name: &str) {
        if let Some(f) = &self.flat {
            tch::no_grad(|| {
                f.m_tensor.shallow_clone().copy_(&Tensor::of_slice(&f.m));
                f.v_tensor.shallow_clone().copy_(&Tensor::of_slice(&f.v));
            });
        }
        self.core.save(ck, name);
    }

    pub fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        self.core.load(ck, name)?;
        if let Some(f) = &mut self.flat {
            let n = f.m.len();
            f.m_tensor.copy_data(&mut f.m, n);
            f.v_tensor.copy_data(&mut f.v, n);
        }
        Ok(())
    }
}

/// Scales the gradients of `params` so that their joint L2 norm is at most `max_norm`, as
/// `torch.nn.utils.clip_grad_norm_` does (factor `max_norm / (norm + 1e-6)` when below 1).
/// Returns the norm before clipping; parameters without a gradient are skipped.
pub fn clip_grad_norm(params: &[Tensor], max_norm: f64) -> f64 {
    let grads: Vec<Tensor> = params
        .iter()
        .map(Tensor::grad)
        .filter(Tensor::defined)
        .collect();
    clip_norm_in_place(&grads, max_norm)
}

/// [`clip_grad_norm`] over gradient buffers held as `grads[group][param]` (undefined = skip).
pub fn clip_grad_norm_of(grads: &[Vec<Tensor>], max_norm: f64) -> f64 {
    let held: Vec<Tensor> = grads
        .iter()
        .flatten()
        .filter(|g| g.defined())
        .map(Tensor::shallow_clone)
        .collect();
    clip_norm_in_place(&held, max_norm)
}

fn clip_norm_in_place(grads: &[Tensor], max_norm: f64) -> f64 {
    tch::no_grad(|| {
        if grads.is_empty() {
            return 0.0;
        }
        let norms: Vec<Tensor> = grads.iter().map(Tensor::norm).collect();
        let total = Tensor::stack(&norms, 0).norm().double_value(&[]);
        let coef = max_norm / (total + 1e-6);
        if coef < 1.0 {
            for g in grads {
                let _ = g.shallow_clone().g_mul_scalar_(coef);
            }
        }
        total
    })
}

/// AdamW as torch.optim.AdamW (amsgrad=False): decoupled weight decay p <- p (1 - lr wd) on
/// every parameter with a gradient, then Adam's step. Weight decay 0 is Adam bit for bit.
#[derive(Debug)]
pub struct AdamW {
    adam: Adam,
    pub weight_decay: f64,
}

impl AdamW {
    pub fn new(groups: Vec<ParamGroup>, beta1: f64, beta2: f64, eps: f64, wd: f64) -> Self {
        AdamW {
            adam: Adam {
                core: Core::new("adamw", groups, &["exp_avg", "exp_avg_sq"]),
                beta1,
                beta2,
                eps,
                flat: None,
            },
            weight_decay: wd,
        }
    }

    pub fn zero_grad(&mut self) {
        self.adam.zero_grad();
    }

    pub fn step(&mut self) {
        let grads = self.adam.core.held_grads();
        self.adam.step_decayed(&grads, self.weight_decay);
    }

    /// One update from `grads[group][param]` (shaped as the parameters; undefined = skip).
    pub fn step_with(&mut self, grads: &[Vec<Tensor>]) {
        self.adam.step_decayed(grads, self.weight_decay);
    }

    pub fn steps(&self) -> u64 {
        self.adam.steps()
    }

    pub fn groups(&self) -> &[ParamGroup] {
        self.adam.groups()
    }

    pub fn save(&self, ck: &mut Checkpoint, name: &str) {
        self.adam.save(ck, name);
    }

    pub fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        self.adam.load(ck, name)
    }
}
