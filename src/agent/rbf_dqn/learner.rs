//! The RBF-DQN learner: value and location heads, their targets, the optimizer, the update
//! without autograd, and the learner on the shared off-policy loop.

use super::config::{Exploration, RbfDqnConfig, TdLoss};
use super::fused::Optimizer;
use crate::agent::batch::{check_batch, input_rows, BatchError};
use crate::agent::hyperparameters::{bad, HyperError, Hyperparameters};
use crate::agent::nn::gaussian::standard_normal;
use crate::agent::nn::layers::{self, Precision, Workspace};
use crate::agent::nn::nets::{named_values, polyak_update, to_vec, Init, Mlp};
use crate::agent::nn::optim::clip_grad_norm_of;
use crate::agent::nn::rbf_kernel::{self, q_at_actions};
use crate::agent::off_policy::{LearnerUpdate, OffPolicyLearner};
use crate::agent::saved::{load_learner, save_learner, Arch};
use crate::buffer::Batch;
use crate::rng::{stream, Rng};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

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

/// What [`RbfDqn::loss_and_output_grads`] computes.
struct HeadPass {
    loss: Tensor,
    /// Q(s, a) - y per transition.
    error: Tensor,
    d_value_out: Tensor,
    d_location_out: Tensor,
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

/// The layer buffers the update reuses: (value, location) of the online and target heads.
#[derive(Debug, Default)]
struct Work {
    online: (Workspace, Workspace),
    target: (Workspace, Workspace),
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
        let (v, c) = self.forward(&self.online, &x, &[], Precision::F32, None);
        (to_vec(&c), to_vec(&v))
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

    /// (values B x N, centroids B x N x A) without autograd; `masks` are dropout masks of the
    /// location head; `work`: the (value, location) buffers to use (the values may live there).
    fn forward(
        &self,
        heads: &Heads,
        x: &Tensor,
        masks: &[Option<Tensor>],
        precision: Precision,
        work: Option<&mut (Workspace, Workspace)>,
    ) -> (Tensor, Tensor) {
        let (wv, wl) = match work {
            Some((v, l)) => (Some(v), Some(l)),
            None => (None, None),
        };
        let (out, _) = layers::forward(&heads.value, x, &[], precision, false, wv);
        let (loc, _) = layers::forward(&heads.location, x, masks, precision, false, wl);
        let (values, _, centroids) = tch::no_grad(|| self.head_outputs(&out, &loc));
        (values, centroids)
    }

    /// (values B x N, tanh of the location output B x N.A, centroids B x N x A) from the raw
    /// outputs of the value and location heads. The tanh is taken in place: `loc` holds it
    /// afterwards (the same bits, one B x N.A tensor fewer).
    fn head_outputs(&self, out: &Tensor, loc: &Tensor) -> (Tensor, Tensor, Tensor) {
        let n = self.cfg.num_centroids as i64;
        let values = if self.cfg.dueling {
            let state = out.narrow(1, 0, 1);
            let adv = out.narrow(1, 1, n);
            let mean = adv.mean_dim(&[1i64][..], true, Kind::Float);
            state + adv - mean
        } else {
            out.shallow_clone()
        };
        let batch = loc.size()[0];
        let mut unit = loc.shallow_clone();
        let _ = unit.tanh_();
        let centroids = if self.cfg.action_bound == 1.0 {
            unit.shallow_clone()
        } else {
            &unit * self.cfg.action_bound
        };
        let centroids = centroids.reshape(&[batch, n, self.action_dim as i64]);
        (values, unit, centroids)
    }

    /// Inverted-dropout masks (0 or 1/(1-p)) for the location head's hidden layers.
    fn dropout_masks(&mut self, batch: usize) -> Vec<Option<Tensor>> {
        let p = self.cfg.dropout;
        if p == 0.0 {
            return Vec::new();
        }
        let keep = (1.0 / (1.0 - p)) as f32;
        self.online
            .location
            .hidden_sizes()
            .into_iter()
            .map(|h| {
                let m: Vec<f32> = (0..batch * h)
                    .map(|_| {
                        if self.dropout_rng.gen::<f64>() < p {
                            0.0
                        } else {
                            keep
                        }
                    })
                    .collect();
                Some(Tensor::of_slice(&m).reshape(&[batch as i64, h as i64]))
            })
            .collect()
    }

    /// max_j Q_target(s', a_j) per transition (or the double-Q estimate).
    fn next_values(&self, x_next: &Tensor, batch: usize, work: &mut Work) -> Vec<f32> {
        let (n, a) = (self.cfg.num_centroids, self.action_dim);
        let beta = self.cfg.beta as f32;
        let precision = self.cfg.precision;
        tch::no_grad(|| {
            let (v_t, c_t) =
                self.forward(&self.target, x_next, &[], precision, Some(&mut work.target));
            if self.cfg.double_q {
                let (v_o, c_o) =
                    self.forward(&self.online, x_next, &[], precision, Some(&mut work.online));
                let c_online = to_vec(&c_o);
                let best = rbf_kernel::best_centroids(&c_online, &to_vec(&v_o), batch, n, a, beta);
                let mut picked = Vec::with_capacity(batch * a);
                for (b, &j) in best.index.iter().enumerate() {
                    picked.extend_from_slice(&c_online[(b * n + j) * a..(b * n + j + 1) * a]);
                }
                let picked = Tensor::of_slice(&picked).reshape(&[batch as i64, a as i64]);
                to_vec(&q_at_actions(&c_t, &v_t, &picked, self.cfg.beta))
            } else {
                rbf_kernel::best_centroids(&to_vec(&c_t), &to_vec(&v_t), batch, n, a, beta).q
            }
        })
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
        let q_next = self.next_values(&x_next, bsz, &mut work);
        let gamma = self.cfg.gamma as f32;
        let y: Vec<f32> = (0..bsz)
            .map(|i| batch.reward[i] + gamma * (1.0 - batch.done[i]) * q_next[i])
            .collect();
        let y = Tensor::of_slice(&y);

        let masks = self.dropout_masks(bsz);
        // Forward and backward by hand, no autograd: the layers in `layers`, the rest in
        // `loss_and_output_grads`.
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
        let actions =
            Tensor::of_slice(&batch.action).reshape(&[bsz as i64, self.action_dim as i64]);
        // Batch weights are 1 without PER or with `buffer.per.apply_is_weights: false`.
        let weighted = !batch.weights.is_empty() && batch.weights.iter().any(|&w| w != 1.0);
        let weights = weighted.then(|| Tensor::of_slice(&batch.weights));
        let head = self.loss_and_output_grads(&out_v, &out_l, &actions, &y, weights.as_ref());
        let (tape_v, tape_l) = (tape_v.expect("recorded"), tape_l.expect("recorded"));
        layers::backward(
            &self.online.value,
            tape_v,
            &head.d_value_out,
            &self.grads[0],
            Some(wv),
        );
        layers::backward(
            &self.online.location,
            tape_l,
            &head.d_location_out,
            &self.grads[1],
            Some(wl),
        );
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
            loss: head.loss.double_value(&[]),
            td_errors: to_vec(&head.error.abs()),
            mean_q: (&head.error + &y).mean(Kind::Float).double_value(&[]),
        })
    }

    /// The loss of Q(s, a) = sum_i softmax_i(-beta d_i) v_i against `y` from the heads' raw
    /// outputs (values or dueling outputs B x N(+1), location B x N.A), and its gradients
    /// with respect to those outputs:
    /// dL/dq_b = w_b l'(q_b - y_b) / B (l' = 2e squared, clamp(e, -delta, delta) Huber); dL/dv_i = dq w_i; dL/dz_i = dq w_i (v_i - q) for the
    /// logits z_i = -beta d_i; d d_i / d c_i = (c_i - a) / d_i; d tanh = 1 - tanh^2. The
    /// forward ops are `q_at_actions`'s, so the loss has its bits. `out_l` holds its tanh
    /// afterwards.
    fn loss_and_output_grads(
        &self,
        out_v: &Tensor,
        out_l: &Tensor,
        actions: &Tensor,
        y: &Tensor,
        weights: Option<&Tensor>,
    ) -> HeadPass {
        let (bsz, n, a) = (
            out_l.size()[0],
            self.cfg.num_centroids as i64,
            self.action_dim as i64,
        );
        let (beta, bound) = (self.cfg.beta, self.cfg.action_bound);
        tch::no_grad(|| {
            let (values, unit, centroids) = self.head_outputs(out_v, out_l);
            let diff = centroids - actions.unsqueeze(1);
            let dist = (diff
                .square()
                .sum_dim_intlist(&[-1i64][..], false, Kind::Float)
                + f64::from(rbf_kernel::DIST_EPS))
            .sqrt();
            let w = (&dist * -beta).softmax(1, Kind::Float);
            let q = (&w * &values).sum_dim_intlist(&[1i64][..], false, Kind::Float);
            let error = &q - y;
            // Per-sample loss and its derivative with respect to the error, times B.
            let (per_sample, d_error) = match self.cfg.loss {
                TdLoss::Squared => (error.square(), &error * 2.0),
                TdLoss::Huber => {
                    let delta = self.cfg.huber_delta;
                    let a = error.abs();
                    let quad = a.clamp_max(delta);
                    let l = &quad * &quad * 0.5 + (a - &quad) * delta;
                    (l, error.clamp(-delta, delta))
                }
            };
            let loss = match weights {
                Some(wt) => (per_sample * wt).mean(Kind::Float),
                None => per_sample.mean(Kind::Float),
            };
            let mut dq = d_error * (1.0 / bsz as f64);
            if let Some(wt) = weights {
                dq *= wt;
            }
            let dv = &w * dq.unsqueeze(1);
            let coef = (&dv * (&values - q.unsqueeze(1))) * -beta / dist;
            let mut dc = diff;
            dc *= coef.unsqueeze(2);
            let mut dc = dc.reshape(&[bsz, n * a]);
            if bound != 1.0 {
                dc *= bound;
            }
            let d_location_out = Tensor::tanh_backward(&dc, &unit);
            let d_value_out = if self.cfg.dueling {
                let mean = dv.mean_dim(&[1i64][..], true, Kind::Float);
                let state = dv.sum_dim_intlist(&[1i64][..], true, Kind::Float);
                Tensor::cat(&[state, dv - mean], 1)
            } else {
                dv
            };
            HeadPass {
                loss,
                error,
                d_value_out,
                d_location_out,
            }
        })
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
