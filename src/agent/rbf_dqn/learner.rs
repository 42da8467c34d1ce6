//! The RBF-DQN learner: value and location heads, their targets, the optimizer, the update
//! without autograd, and the learner on the shared off-policy loop.

use super::config::{Exploration, RbfDqnConfig, TdLoss};
use super::fused::Optimizer;
use super::head::{self, HeadBatch, HeadGrads, HeadLoss, HeadShape, RowScratch};
use crate::agent::batch::{check_batch, input_rows, BatchError};
use crate::agent::hyperparameters::{bad, HyperError, Hyperparameters};
use crate::agent::nn::gaussian::standard_normal;
use crate::agent::nn::layers::{self, Precision, Workspace};
use crate::agent::nn::nets::{named_values, polyak_update, to_vec, Init, Mlp};
use crate::agent::nn::optim::clip_grad_norm_of;
use crate::agent::nn::rbf_kernel::{self, q_at_actions};
use crate::agent::off_policy::{LearnerUpdate, OffPolicyLearner};
use crate::agent::saved::{load_learner, save_learner, Arch};
use crate::agent::simd::{self, tanh_in_place};
use crate::buffer::Batch;
use crate::rng::{bernoulli_fill, stream, Rng};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use tch::Tensor;

#[cfg(test)]
mod tests;

/// What one gradient step reports.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateOutput {
    /// The loss that was minimised (IS-weighted when weights were applied).
    pub loss: f64,
    /// |y - Q(s, a)| per transition, for PER priority updates.
    pub td_errors: Vec<f32>,
    /// The batch's mean Q(s, a).
    pub mean_q: f64,
}

/// Values (B x N) and centroids (B x N.A) of one set of heads for a batch.
#[derive(Debug, Default)]
struct HeadValues {
    values: Vec<f32>,
    centroids: Vec<f32>,
    /// The value network's raw output (B x N(+1)).
    value_out: Vec<f32>,
}

/// One set of heads (online or target).
#[derive(Debug)]
struct Heads {
    value: Mlp,
    location: Mlp,
}

impl Heads {
    fn named_parameters(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut p = self.value.named_parameters(&format!("{prefix}/value"));
        p.extend(
            self.location
                .named_parameters(&format!("{prefix}/location")),
        );
        p
    }
}

/// The buffers the update reuses: the layers' (value, location) of the online and target
/// heads, and the head pass's.
#[derive(Debug, Default)]
struct Work {
    online: (Workspace, Workspace),
    target: (Workspace, Workspace),
    next_online: HeadValues,
    next_target: HeadValues,
    /// The online heads on s: raw value output and the tanh of the location output.
    value_out: Vec<f32>,
    unit: Vec<f32>,
    picked: Vec<f32>,
    q_next: Vec<f32>,
    error: Vec<f32>,
    /// The loss's gradients with respect to the value and location outputs, and the location
    /// head's dropout masks, reused tensors.
    d_value_out: Option<Tensor>,
    d_location_out: Option<Tensor>,
    masks: Vec<Option<Tensor>>,
    rows: RowScratch,
}

/// A copy of the f32 tensor `t`'s values in `out`.
fn copy_into(t: &Tensor, out: &mut Vec<f32>) {
    let n = t.numel();
    out.resize(n, 0.0);
    t.copy_data(out, n);
}

/// The learner state beside the tensors.
#[derive(Debug, Serialize, Deserialize)]
struct SavedState {
    config: RbfDqnConfig,
    obs_dim: usize,
    goal_dim: usize,
    action_dim: usize,
    gradient_steps: u64,
    dropout_rng: Rng,
    explore_rng: Rng,
}

/// The RBF-DQN learner: online and target heads, optimizer, random streams, counters.
#[derive(Debug)]
pub struct RbfDqn {
    cfg: RbfDqnConfig,
    obs_dim: usize,
    goal_dim: usize,
    action_dim: usize,
    online: Heads,
    target: Heads,
    optimizer: Optimizer,
    /// Gradient buffers of the online heads, [value, location], written by every update.
    grads: Vec<Vec<Tensor>>,
    work: Work,
    dropout_rng: Rng,
    explore_rng: Rng,
    gradient_steps: u64,
}

impl RbfDqn {
    /// Networks initialised from the run seed (streams `rbf_dqn/init` 0 and 1 for the value and
    /// location heads), target = copy of online.
    pub fn new(
        cfg: RbfDqnConfig,
        obs_dim: usize,
        goal_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Result<Self, HyperError> {
        cfg.validate()?;
        if obs_dim + goal_dim < 1 {
            return Err(bad(
                "obs_dim",
                "observation plus goal must have at least one entry".into(),
            ));
        }
        if action_dim < 1 {
            return Err(bad("action_dim", "must be at least 1, got 0".into()));
        }
        let input_dim = obs_dim + goal_dim;
        let n = cfg.num_centroids;

        let mut value_sizes = vec![input_dim];
        value_sizes.extend(&cfg.value_hidden);
        value_sizes.push(if cfg.dueling { n + 1 } else { n });
        let value = Mlp::new(
            &value_sizes,
            |_| Init::TorchDefault,
            &mut stream(seed, "rbf_dqn/init", 0),
        );

        let mut location_sizes = vec![input_dim];
        location_sizes.extend(&cfg.location_hidden);
        location_sizes.push(n * action_dim);
        let last = location_sizes.len() - 2;
        let location = Mlp::new(
            &location_sizes,
            |l| {
                if l == last {
                    Init::Uniform {
                        weight: 0.1,
                        bias: 1.0,
                    }
                } else if l == 0 {
                    Init::XavierUniformZeroBias
                } else {
                    Init::TorchDefault
                }
            },
            &mut stream(seed, "rbf_dqn/init", 1),
        );
        let online = Heads { value, location };
        // Hard copy at the start.
        let target = Heads {
            value: online.value.frozen_copy(),
            location: online.location.frozen_copy(),
        };
        let optimizer = Optimizer::new(
            &cfg,
            vec![
                (online.value.parameters(), cfg.lr),
                (online.location.parameters(), cfg.lr_location),
            ],
        );
        let grads = vec![
            layers::gradient_buffers(&online.value),
            layers::gradient_buffers(&online.location),
        ];
        Ok(RbfDqn {
            obs_dim,
            grads,
            work: Work::default(),
            goal_dim,
            action_dim,
            online,
            target,
            optimizer,
            dropout_rng: stream(seed, "rbf_dqn/dropout", 0),
            explore_rng: stream(seed, "rbf_dqn/explore", 0),
            gradient_steps: 0,
            cfg,
        })
    }

    pub fn config(&self) -> &RbfDqnConfig {
        &self.cfg
    }

    /// Length of the network input, observation ++ desired goal.
    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.goal_dim
    }

    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    pub fn gradient_steps(&self) -> u64 {
        self.gradient_steps
    }

    /// epsilon = 1 / episode^(1/p), episodes counted from 1 (episode 0 is treated as 1).
    pub fn epsilon(&self, episode: u64) -> f64 {
        1.0 / (episode.max(1) as f64).powf(1.0 / self.cfg.epsilon_power)
    }

    /// The exploration parameter in effect: epsilon, or the Gaussian noise std.
    pub fn exploration_value(&self, episode: u64) -> f64 {
        match self.cfg.exploration {
            Exploration::EpsilonGreedy => self.epsilon(episode),
            Exploration::Gaussian => self.cfg.noise_std,
        }
    }

    /// An action in [-bound, bound]^A for `input` (observation ++ desired goal). Without
    /// `explore` it is the greedy action and draws no random numbers.
    pub fn act(&mut self, input: &[f32], explore: bool, episode: u64) -> Vec<f32> {
        let bound = self.cfg.action_bound as f32;
        if explore && self.cfg.exploration == Exploration::EpsilonGreedy {
            let eps = self.epsilon(episode);
            if self.explore_rng.gen::<f64>() < eps {
                return (0..self.action_dim)
                    .map(|_| self.explore_rng.gen_range(-bound..=bound))
                    .collect();
            }
        }
        let mut action = self.greedy_action(input);
        if explore && self.cfg.exploration == Exploration::Gaussian {
            let std = self.cfg.noise_std as f32;
            for x in &mut action {
                let z = standard_normal(&mut self.explore_rng) as f32;
                *x = (*x + std * z).clamp(-bound, bound);
            }
        }
        action
    }

    /// The best centroid of the online net (eval mode) for one input.
    pub fn greedy_action(&self, input: &[f32]) -> Vec<f32> {
        let (centroids, values) = self.centroids_and_values(input);
        let a = self.action_dim;
        let best = rbf_kernel::best_centroids(
            &centroids,
            &values,
            1,
            self.cfg.num_centroids,
            a,
            self.cfg.beta as f32,
        );
        let j = best.index[0];
        centroids[j * a..(j + 1) * a].to_vec()
    }

    /// Centroids (N x A) and values (N) of the online net in eval mode for one input.
    pub fn centroids_and_values(&self, input: &[f32]) -> (Vec<f32>, Vec<f32>) {
        assert_eq!(
            input.len(),
            self.input_dim(),
            "rbf_dqn: input must be observation ++ desired goal ({} values)",
            self.input_dim()
        );
        let x = Tensor::of_slice(input).reshape(&[1, self.input_dim() as i64]);
        let mut out = HeadValues::default();
        self.forward(&self.online, &x, Precision::F32, None, &mut out);
        (out.centroids, out.values)
    }

    /// Q(s, a_m) of the online net (eval mode) for one input and M actions (M x A).
    pub fn q_values(&self, input: &[f32], actions: &[f32]) -> Vec<f32> {
        let a = self.action_dim;
        assert_eq!(actions.len() % a, 0, "rbf_dqn: actions must be M x A");
        let m = (actions.len() / a) as i64;
        let (centroids, values) = self.centroids_and_values(input);
        let n = self.cfg.num_centroids as i64;
        let c = Tensor::of_slice(&centroids)
            .reshape(&[1, n, a as i64])
            .expand(&[m, n, a as i64], false);
        let v = Tensor::of_slice(&values)
            .reshape(&[1, n])
            .expand(&[m, n], false);
        let acts = Tensor::of_slice(actions).reshape(&[m, a as i64]);
        to_vec(&q_at_actions(&c, &v, &acts, self.cfg.beta))
    }

    fn head_shape(&self) -> HeadShape {
        HeadShape {
            num_centroids: self.cfg.num_centroids,
            action_dim: self.action_dim,
            beta: self.cfg.beta as f32,
            action_bound: self.cfg.action_bound as f32,
            dueling: self.cfg.dueling,
        }
    }

    /// Values (B x N) and centroids (B x N.A) of `heads` for `x` without autograd, into `out`;
    /// `work`: the (value, location) layer buffers to use.
    fn forward(
        &self,
        heads: &Heads,
        x: &Tensor,
        precision: Precision,
        work: Option<&mut (Workspace, Workspace)>,
        out: &mut HeadValues,
    ) {
        let (wv, wl) = match work {
            Some((v, l)) => (Some(v), Some(l)),
            None => (None, None),
        };
        let shape = self.head_shape();
        let (value_out, _) = layers::forward(&heads.value, x, &[], precision, false, wv);
        copy_into(&value_out, &mut out.value_out);
        head::batch_values(&shape, &out.value_out, &mut out.values);
        let (loc, _) = layers::forward(&heads.location, x, &[], precision, false, wl);
        copy_into(&loc, &mut out.centroids);
        tanh_in_place(&mut out.centroids);
        head::scale_centroids(&shape, &mut out.centroids);
    }

    /// Inverted-dropout masks (0 or 1/(1-p)) for the location head's hidden layers.
    /// Drawn into the reused tensors of `slots`.
    fn dropout_masks(
        &mut self,
        batch: usize,
        slots: &mut Vec<Option<Tensor>>,
    ) -> Vec<Option<Tensor>> {
        let p = self.cfg.dropout;
        if p == 0.0 {
            return Vec::new();
        }
        let keep = (1.0 / (1.0 - p)) as f32;
        let sizes = self.online.location.hidden_sizes();
        slots.resize_with(sizes.len(), || None);
        sizes
            .into_iter()
            .zip(slots.iter_mut())
            .map(|(h, slot)| {
                let mask = layers::reused(slot, &[batch as i64, h as i64]);
                simd::with_f32_mut(&[&mask], |m| {
                    bernoulli_fill(&mut self.dropout_rng, p, 0.0, keep, &mut m[0][..]);
                });
                Some(mask)
            })
            .collect()
    }

    /// max_j Q_target(s', a_j) per transition (or the double-Q estimate), in `work.q_next`.
    fn next_values(&self, x_next: &Tensor, batch: usize, work: &mut Work) {
        let (n, a) = (self.cfg.num_centroids, self.action_dim);
        let beta = self.cfg.beta as f32;
        let precision = self.cfg.precision;
        let t = &mut work.next_target;
        self.forward(&self.target, x_next, precision, Some(&mut work.target), t);
        if self.cfg.double_q {
            let o = &mut work.next_online;
            self.forward(&self.online, x_next, precision, Some(&mut work.online), o);
            let best = rbf_kernel::best_centroids(&o.centroids, &o.values, batch, n, a, beta);
            work.picked.clear();
            for (b, &j) in best.index.iter().enumerate() {
                work.picked
                    .extend_from_slice(&o.centroids[(b * n + j) * a..][..a]);
            }
            work.q_next.resize(batch, 0.0);
            head::q_at_actions(
                &self.head_shape(),
                &t.values,
                &t.centroids,
                &work.picked,
                &mut work.rows,
                &mut work.q_next,
            );
        } else {
            work.q_next = rbf_kernel::best_centroids(&t.centroids, &t.values, batch, n, a, beta).q;
        }
    }

    /// One gradient step on `batch`, then the Polyak target update.
    pub fn update(&mut self, batch: &Batch) -> Result<UpdateOutput, BatchError> {
        check_batch(
            "rbf_dqn",
            batch,
            (self.obs_dim, self.goal_dim, self.action_dim),
        )?;
        let bsz = batch.size;
        let (o, g) = (self.obs_dim, self.goal_dim);
        let x = input_rows(&batch.obs, &batch.desired_goal, bsz, o, g);
        let x_next = input_rows(&batch.next_obs, &batch.desired_goal, bsz, o, g);

        let mut work = std::mem::take(&mut self.work);
        self.next_values(&x_next, bsz, &mut work);
        let gamma = self.cfg.gamma as f32;
        let y: Vec<f32> = (0..bsz)
            .map(|i| batch.reward[i] + gamma * (1.0 - batch.done[i]) * work.q_next[i])
            .collect();

        let masks = self.dropout_masks(bsz, &mut work.masks);
        // Forward and backward by hand, no autograd: the layers in `layers`, the rest in
        // `head::loss_and_grads`.
        let precision = self.cfg.precision;
        let (wv, wl) = (&mut work.online.0, &mut work.online.1);
        let (out_v, tape_v) =
            layers::forward(&self.online.value, &x, &[], precision, true, Some(&mut *wv));
        let (out_l, tape_l) = layers::forward(
            &self.online.location,
            &x,
            &masks,
            precision,
            true,
            Some(&mut *wl),
        );
        copy_into(&out_v, &mut work.value_out);
        copy_into(&out_l, &mut work.unit);
        tanh_in_place(&mut work.unit);
        // Batch weights are 1 without PER or with `buffer.per.apply_is_weights: false`.
        let weighted = !batch.weights.is_empty() && batch.weights.iter().any(|&w| w != 1.0);
        let d_value_out = layers::reused(&mut work.d_value_out, &out_v.size());
        let d_location_out = layers::reused(&mut work.d_location_out, &out_l.size());
        let loss = simd::with_f32_mut(&[&d_value_out, &d_location_out], |d| {
            let [dv, dl] = d else {
                unreachable!("two tensors")
            };
            self.head_pass(
                &mut work,
                (&batch.action, &y),
                weighted.then_some(&batch.weights[..]),
                (dv, dl),
            )
        });
        let (tape_v, tape_l) = (tape_v.expect("recorded"), tape_l.expect("recorded"));
        let (wv, wl) = (&mut work.online.0, &mut work.online.1);
        layers::backward(
            &self.online.value,
            tape_v,
            &d_value_out,
            &self.grads[0],
            Some(wv),
        );
        layers::backward(
            &self.online.location,
            tape_l,
            &d_location_out,
            &self.grads[1],
            Some(wl),
        );
        let td_errors = work.error.iter().map(|e| e.abs()).collect();
        let sum_q: f64 = work
            .error
            .iter()
            .zip(&y)
            .map(|(&e, &y)| f64::from(e + y))
            .sum();
        self.work = work;
        if let Some(max_norm) = self.cfg.max_grad_norm {
            clip_grad_norm_of(&self.grads, max_norm);
        }
        match &mut self.optimizer {
            Optimizer::Rmsprop(o) => {
                let targets = [
                    self.target.value.parameters(),
                    self.target.location.parameters(),
                ];
                o.step_with(&self.grads, Some((&targets, self.cfg.tau)));
            }
            Optimizer::Adam(o) => {
                o.step_with(&self.grads);
                polyak_update(&self.target.value, &self.online.value, self.cfg.tau);
                polyak_update(&self.target.location, &self.online.location, self.cfg.tau);
            }
        }
        self.gradient_steps += 1;
        Ok(UpdateOutput {
            loss,
            td_errors,
            mean_q: sum_q / bsz as f64,
        })
    }

    /// The loss of the online heads' outputs in `work` (`value_out`, `unit`) at the batch's
    /// actions against `y`, and its gradients with respect to them in `d` (value, location;
    /// see [`head::loss_and_grads`]).
    fn head_pass(
        &self,
        work: &mut Work,
        (actions, y): (&[f32], &[f32]),
        weights: Option<&[f32]>,
        d: (&mut [f32], &mut [f32]),
    ) -> f64 {
        let loss = match self.cfg.loss {
            TdLoss::Squared => HeadLoss::Squared,
            TdLoss::Huber => HeadLoss::Huber {
                delta: self.cfg.huber_delta as f32,
            },
        };
        work.error.resize(y.len(), 0.0);
        let batch = HeadBatch {
            value_out: &work.value_out,
            unit: &work.unit,
            actions,
            y,
            weights,
        };
        let mut grads = HeadGrads {
            error: &mut work.error,
            d_value_out: d.0,
            d_location_out: d.1,
        };
        head::loss_and_grads(&self.head_shape(), loss, &batch, &mut work.rows, &mut grads)
    }

    /// Multiply-adds of the network layers in one update on `batch` transitions: target forward
    /// (and the online forward on s' for double-Q), online forward, and a backward pass of
    /// twice the forward.
    pub fn update_matmul_macs(&self, batch: usize) -> u64 {
        let fwd = self.online.value.forward_macs(batch) + self.online.location.forward_macs(batch);
        let next = if self.cfg.double_q { 2 * fwd } else { fwd };
        next + 3 * fwd
    }

    /// Number of trainable parameters.
    pub fn num_parameters(&self) -> usize {
        self.online.value.numel() + self.online.location.numel()
    }

    /// Every online and target parameter by name (copies), for comparisons.
    pub fn parameter_values(&self) -> Vec<(String, Vec<f32>)> {
        named_values(self.all_named_parameters())
    }

    fn all_named_parameters(&self) -> Vec<(String, Tensor)> {
        let mut p = self.online.named_parameters("online");
        p.extend(self.target.named_parameters("target"));
        p
    }

    /// Writes sections `<prefix>/learner` (config, dims, counters, random streams),
    /// `<prefix>/networks` and `<prefix>/optimizer/{state,meta}`.
    pub fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        let state = SavedState {
            config: self.cfg.clone(),
            obs_dim: self.obs_dim,
            goal_dim: self.goal_dim,
            action_dim: self.action_dim,
            gradient_steps: self.gradient_steps,
            dropout_rng: self.dropout_rng.clone(),
            explore_rng: self.explore_rng.clone(),
        };
        save_learner(ck, prefix, &state, &self.all_named_parameters());
        self.optimizer.save(ck, &format!("{prefix}/optimizer"));
    }

    /// Restores what [`RbfDqn::save`] wrote. The architecture (dims, N, hidden sizes, dueling)
    /// must match; the other hyperparameters are this learner's. Nothing is changed on error.
    pub fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        let arch = |dims: (usize, usize, usize), c: &RbfDqnConfig| {
            let (o, g, a) = dims;
            let heads = (
                c.num_centroids,
                c.value_hidden.clone(),
                c.location_hidden.clone(),
                c.dueling,
            );
            format!("{:?}", (o, g, a, heads))
        };
        let ours = arch((self.obs_dim, self.goal_dim, self.action_dim), &self.cfg);
        let mut params = self.all_named_parameters();
        let optimizer = &mut self.optimizer;
        // The optimizer checks its own sections before changing anything.
        let saved: SavedState = load_learner(
            ck,
            prefix,
            Arch {
                label: "(obs, goal, action, (N, value_hidden, location_hidden, dueling)) = ",
                ours,
                of_saved: |s: &SavedState| arch((s.obs_dim, s.goal_dim, s.action_dim), &s.config),
            },
            &mut params,
            |ck| optimizer.load(ck, &format!("{prefix}/optimizer")),
        )?;
        self.gradient_steps = saved.gradient_steps;
        self.dropout_rng = saved.dropout_rng;
        self.explore_rng = saved.explore_rng;
        Ok(())
    }
}

impl OffPolicyLearner for RbfDqn {
    fn act(&mut self, input: &[f32], explore: bool, episode: u64, _env_steps: u64) -> Vec<f32> {
        RbfDqn::act(self, input, explore, episode)
    }

    fn update(&mut self, batch: &Batch) -> anyhow::Result<LearnerUpdate> {
        let out = RbfDqn::update(self, batch)?;
        Ok(LearnerUpdate {
            loss: out.loss,
            td_errors: out.td_errors,
            diagnostics: vec![("mean_q", out.mean_q)],
        })
    }

    fn exploration(&self, episode: u64, _env_steps: u64) -> f64 {
        self.exploration_value(episode)
    }

    fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        RbfDqn::save(self, ck, prefix)
    }

    fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        RbfDqn::load(self, ck, prefix)
    }

    fn layer_precision(&self) -> Option<&'static str> {
        Some(self.config().precision.name())
    }
}
