//! The SAC learner: actor, critics, their targets, the entropy coefficient, the optimizers and
//! its update.

use super::config::{AutoOr, SacConfig};
use crate::agent::batch::{row, BatchError, BatchTensors};
use crate::agent::hyperparameters::{bad, check_at_least, HyperError, Hyperparameters};
use crate::agent::nn::gaussian::{
    normal_tensor, normal_vec, squashed_objective_gradient, squashed_sample, squashed_sample_with,
    SquashedDraws,
};
use crate::agent::nn::layers::{self, gradient_buffers, Precision, Workspace};
use crate::agent::nn::nets::{
    flatten_parameters, named_values, polyak_update_flat, to_vec, Init, Mlp,
};
use crate::agent::nn::optim::{Adam, ParamGroup};
use crate::agent::off_policy::actor_critic::{
    critic_loss_and_gradients, min_q_with, neg_mean_min_q_and_action_gradient, uniform_action,
    workspaces,
};
use crate::agent::off_policy::{LearnerUpdate, OffPolicyLearner};
use crate::agent::saved::{load_learner, load_optimizers, save_learner, Arch};
use crate::buffer::Batch;
use crate::rng::{stream, Rng};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

#[derive(Debug, Serialize, Deserialize)]
struct SavedState {
    config: SacConfig,
    dims: (usize, usize, usize),
    updates: u64,
    explore_rng: Rng,
    update_rng: Rng,
}

/// What one SAC update did, beyond the critic loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SacUpdateInfo {
    pub critic_loss: f64,
    pub actor_loss: f64,
    /// The coefficient the update used (before its own step on log alpha).
    pub ent_coef: f64,
}

/// The SAC learner: actor, critics, critic targets, log alpha, optimizers, random streams.
#[derive(Debug)]
pub struct Sac {
    cfg: SacConfig,
    obs_dim: usize,
    goal_dim: usize,
    action_dim: usize,
    target_entropy: f64,
    /// Trunk and both heads: outputs [mean (A), log_std (A)].
    actor: Mlp,
    critics: Vec<Mlp>,
    critic_targets: Vec<Mlp>,
    log_alpha: Tensor,
    actor_opt: Adam,
    critic_opt: Adam,
    alpha_opt: Adam,
    /// The parameters of the critics (all in one) and their targets as flat tensors that the
    /// networks' weights and biases are views of (the actor's is in `actor_opt`).
    flat_critics: Tensor,
    flat_critic_targets: Tensor,
    /// Gradient buffers of the critics' parameters, written by the hand-written backward.
    critic_grads: Vec<Tensor>,
    /// Reused layer buffers of the critics' and the target critics' passes.
    critic_work: Vec<Workspace>,
    target_work: Vec<Workspace>,
    /// The actor's gradient buffers (written by the hand-written backward), its layer buffers
    /// on s and on s', and the gradient with respect to its outputs.
    actor_grads: Vec<Tensor>,
    actor_work: Workspace,
    actor_next_work: Workspace,
    actor_d_out: Vec<f32>,
    explore_rng: Rng,
    update_rng: Rng,
    updates: u64,
    last: Option<SacUpdateInfo>,
}

/// What the actor's step takes from the policy's draws on s: the actor's raw output and its
/// tape, the standard normal noise, the squashed action and its log-density.
struct ActorDraws<'a> {
    out: &'a Tensor,
    tape: layers::Tape,
    noise: &'a [f32],
    action: &'a Tensor,
    log_prob: &'a Tensor,
}

impl Sac {
    /// Networks from the run seed (stream `sac/init`: 0 actor, 1.. critics), targets = copies.
    pub fn new(
        cfg: SacConfig,
        obs_dim: usize,
        goal_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Result<Self, HyperError> {
        cfg.validate()?;
        if obs_dim + goal_dim < 1 {
            return Err(bad(
                "obs_dim",
                "observation plus goal must not be empty".into(),
            ));
        }
        check_at_least("action_dim", action_dim, 1)?;
        let input = obs_dim + goal_dim;
        let sizes = |i: usize, out: usize| {
            let mut s = vec![i];
            s.extend(&cfg.net_arch);
            s.push(out);
            s
        };
        // One output layer for both heads: the same as two Linear(h, A) heads.
        let mut actor = Mlp::new(
            &sizes(input, 2 * action_dim),
            |_| Init::TorchDefault,
            &mut stream(seed, "sac/init", 0),
        );
        let mut critics: Vec<Mlp> = (0..cfg.n_critics)
            .map(|i| {
                Mlp::new(
                    &sizes(input + action_dim, 1),
                    |_| Init::TorchDefault,
                    &mut stream(seed, "sac/init", 1 + i as u64),
                )
            })
            .collect();
        let mut critic_targets: Vec<Mlp> = critics.iter().map(Mlp::frozen_copy).collect();
        let flat_actor = flatten_parameters(&mut [&mut actor]);
        let flat_critics = flatten_parameters(&mut critics.iter_mut().collect::<Vec<_>>());
        let flat_critic_targets =
            flatten_parameters(&mut critic_targets.iter_mut().collect::<Vec<_>>());
        let init_alpha = match cfg.ent_coef {
            AutoOr::Auto(_) => cfg.ent_coef_init,
            AutoOr::Value(v) => v,
        };
        let log_alpha = Tensor::of_slice(&[init_alpha.ln() as f32]).set_requires_grad(true);
        let target_entropy = match cfg.target_entropy {
            AutoOr::Auto(_) => -(action_dim as f64),
            AutoOr::Value(v) => v,
        };
        let adam = |params: Vec<Tensor>| {
            Adam::new(
                vec![ParamGroup::new(params, cfg.lr)],
                0.9,
                0.999,
                cfg.adam_eps,
            )
        };
        let critic_grads = critics.iter().flat_map(gradient_buffers).collect();
        let flat_adam = |flat: &Tensor, params: Vec<Tensor>| {
            Adam::over_flat(flat, params, cfg.lr, 0.9, 0.999, cfg.adam_eps)
        };
        Ok(Sac {
            actor_opt: flat_adam(&flat_actor, actor.parameters()),
            critic_opt: flat_adam(
                &flat_critics,
                critics.iter().flat_map(Mlp::parameters).collect(),
            ),
            alpha_opt: adam(vec![log_alpha.shallow_clone()]),
            flat_critics,
            flat_critic_targets,
            critic_grads,
            critic_work: workspaces(cfg.n_critics),
            target_work: workspaces(cfg.n_critics),
            actor_grads: gradient_buffers(&actor),
            actor_work: Workspace::default(),
            actor_next_work: Workspace::default(),
            actor_d_out: Vec::new(),
            obs_dim,
            goal_dim,
            action_dim,
            target_entropy,
            actor,
            critics,
            critic_targets,
            log_alpha,
            explore_rng: stream(seed, "sac/explore", 0),
            update_rng: stream(seed, "sac/update", 0),
            updates: 0,
            last: None,
            cfg,
        })
    }

    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.goal_dim
    }

    pub fn target_entropy(&self) -> f64 {
        self.target_entropy
    }

    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// What the last update did (not saved in checkpoints).
    pub fn last_update(&self) -> Option<SacUpdateInfo> {
        self.last
    }

    fn learns_alpha(&self) -> bool {
        matches!(self.cfg.ent_coef, AutoOr::Auto(_))
    }

    /// The entropy coefficient alpha in effect.
    pub fn ent_coef(&self) -> f64 {
        self.log_alpha.double_value(&[0]).exp()
    }

    /// (mean, clamped log_std), each B x A, for rows `x`.
    pub fn policy(&self, x: &Tensor) -> (Tensor, Tensor) {
        self.heads(&self.actor.forward(x))
    }

    /// (mean, clamped log_std) from the actor's output.
    fn heads(&self, out: &Tensor) -> (Tensor, Tensor) {
        let a = self.action_dim as i64;
        let log_std = out
            .narrow(1, a, a)
            .clamp(self.cfg.log_std_min, self.cfg.log_std_max);
        (out.narrow(1, 0, a), log_std)
    }

    /// tanh(mean) for one input; draws no random numbers.
    pub fn greedy_action(&self, input: &[f32]) -> Vec<f32> {
        assert_eq!(
            input.len(),
            self.input_dim(),
            "sac: input must be observation ++ desired goal"
        );
        to_vec(&tch::no_grad(|| self.policy(&row(input)).0.tanh()))
    }

    /// Uniform random while `env_steps < learning_starts`, then a draw of the squashed
    /// Gaussian; without `explore`, tanh(mean).
    pub fn act(&mut self, input: &[f32], explore: bool, env_steps: u64) -> Vec<f32> {
        if !explore {
            return self.greedy_action(input);
        }
        if env_steps < self.cfg.learning_starts as u64 {
            return uniform_action(&mut self.explore_rng, self.action_dim);
        }
        let noise = normal_tensor(&mut self.explore_rng, 1, self.action_dim);
        tch::no_grad(|| {
            let (mean, log_std) = self.policy(&row(input));
            to_vec(&squashed_sample(&mean, &log_std, &noise).0)
        })
    }

    /// The critics' targets r + gamma (1 - done) (min Q'(s', a') - alpha log pi(a'|s')), with
    /// a' drawn from the current policy at s'.
    fn critic_targets_y(&mut self, bt: &BatchTensors, alpha: f64) -> Tensor {
        let noise_next = normal_tensor(&mut self.update_rng, bt.size, self.action_dim);
        let correction = self.cfg.squash_correction;
        tch::no_grad(|| {
            let (out_next, _) = layers::forward(
                &self.actor,
                &bt.x_next,
                &[],
                Precision::F32,
                false,
                Some(&mut self.actor_next_work),
            );
            let (m, s) = self.heads(&out_next);
            let (a_next, log_next) = squashed_sample_with(&m, &s, &noise_next, correction);
            let q_next = min_q_with(
                &self.critic_targets,
                &bt.x_next,
                &a_next,
                &mut self.target_work,
            ) - log_next * alpha;
            &bt.reward + (1.0 - &bt.done) * q_next * self.cfg.gamma
        })
    }

    /// The actor's step through the updated critics, without autograd: the critics' term gives
    /// d(-mean min Q)/da_pi (input gradients only; SB3 also computes the critics' weight
    /// gradients and drops them), the squashed Gaussian's gradient is in closed form, and the
    /// actor's layers run backward by hand. Returns the actor's loss.
    fn actor_step(&mut self, x: &Tensor, draws: ActorDraws<'_>, alpha: f64) -> Tensor {
        let (b, a) = (x.size()[0] as usize, self.action_dim);
        let (neg_q, d_a) = neg_mean_min_q_and_action_gradient(&self.critics, x, draws.action);
        let actor_loss = (draws.log_prob * alpha).mean(Kind::Float) + neg_q;
        let raw_log_std = to_vec(&draws.out.narrow(1, a as i64, a as i64));
        let squashed = SquashedDraws {
            action_dim: a,
            raw_log_std: &raw_log_std,
            log_std_bounds: (self.cfg.log_std_min, self.cfg.log_std_max),
            noise: draws.noise,
            action: &to_vec(draws.action),
            correction: self.cfg.squash_correction,
        };
        self.actor_d_out.resize(2 * b * a, 0.0);
        let w = (alpha / b as f64) as f32;
        squashed_objective_gradient(&squashed, &to_vec(&d_a), w, &mut self.actor_d_out);
        let d_out = Tensor::of_slice(&self.actor_d_out).reshape(&[b as i64, 2 * a as i64]);
        layers::backward(
            &self.actor,
            draws.tape,
            &d_out,
            &self.actor_grads,
            Some(&mut self.actor_work),
        );
        self.actor_opt
            .step_with(&[self.actor_grads.iter().map(Tensor::shallow_clone).collect()]);
        actor_loss
    }

    /// One update of entropy coefficient, critics and actor on `batch` (SB3's order), then
    /// the target update when due. The loss is the critics'.
    pub fn update(&mut self, batch: &Batch) -> Result<LearnerUpdate, BatchError> {
        let dims = (self.obs_dim, self.goal_dim, self.action_dim);
        let bt = BatchTensors::new("sac", batch, dims)?;
        let (b, a) = (bt.size, self.action_dim);
        self.updates += 1;

        // (1) actions of the current policy with their log-densities; the actor's pass keeps
        // what its backward in (4) needs.
        let noise_pi = normal_vec(&mut self.update_rng, b * a);
        let noise_t = Tensor::of_slice(&noise_pi).reshape(&[b as i64, a as i64]);
        let (out_pi, tape) = layers::forward(
            &self.actor,
            &bt.x,
            &[],
            Precision::F32,
            true,
            Some(&mut self.actor_work),
        );
        let (mean, log_std) = self.heads(&out_pi);
        let correction = self.cfg.squash_correction;
        let (a_pi, log_pi) =
            tch::no_grad(|| squashed_sample_with(&mean, &log_std, &noise_t, correction));

        // (2) the entropy coefficient.
        let alpha = self.ent_coef();
        if self.learns_alpha() {
            // alpha loss -(log alpha * err): its gradient is -err (autograd's bits, no graph).
            let err = (log_pi.detach() + self.target_entropy).mean(Kind::Float);
            let grad = err.neg().reshape(&[1]);
            self.alpha_opt.step_with(&[vec![grad]]);
        }

        // (3) critics.
        let y = self.critic_targets_y(&bt, alpha);
        let xa = Tensor::cat(&[&bt.x, &bt.action], 1);
        let (critic_loss, q1) = critic_loss_and_gradients(
            &self.critics,
            &xa,
            &y,
            &bt,
            0.5,
            &self.critic_grads,
            &mut self.critic_work,
        );
        self.critic_opt.step_with(&[self
            .critic_grads
            .iter()
            .map(Tensor::shallow_clone)
            .collect()]);

        // (4) actor, through the updated critics.
        let draws = ActorDraws {
            out: &out_pi,
            tape: tape.expect("recorded"),
            noise: &noise_pi,
            action: &a_pi,
            log_prob: &log_pi,
        };
        let actor_loss = self.actor_step(&bt.x, draws, alpha);

        // (5) targets.
        if self
            .updates
            .is_multiple_of(self.cfg.target_update_interval as u64)
        {
            polyak_update_flat(&self.flat_critic_targets, &self.flat_critics, self.cfg.tau);
        }
        let loss = critic_loss.double_value(&[]);
        self.last = Some(SacUpdateInfo {
            critic_loss: loss,
            actor_loss: actor_loss.double_value(&[]),
            ent_coef: alpha,
        });
        Ok(LearnerUpdate {
            loss,
            td_errors: to_vec(&(&q1 - &y).abs()),
            diagnostics: vec![
                ("mean_q", q1.mean(Kind::Float).double_value(&[])),
                ("actor_loss", actor_loss.double_value(&[])),
                ("entropy_coefficient", alpha),
            ],
        })
    }

    /// Layer multiply-adds of one update on `batch` transitions (backward = twice forward).
    pub fn update_macs(&self, batch: usize) -> f64 {
        let fa = self.actor.forward_macs(batch) as f64;
        let fc = self.critics[0].forward_macs(batch) as f64;
        let n = self.critics.len() as f64;
        // Actor on s (forward, later backward); actor on s' and target critics (forward);
        // critics forward and backward; critics on (s, a_pi) forward and backward (their input
        // gradients only).
        3.0 * fa + (fa + n * fc) + 3.0 * n * fc + 2.0 * n * fc
    }

    pub fn num_parameters(&self) -> usize {
        self.actor.numel() + self.critics.iter().map(Mlp::numel).sum::<usize>() + 1
    }

    fn named_parameters(&self) -> Vec<(String, Tensor)> {
        let mut p = self.actor.named_parameters("actor");
        for (i, (c, t)) in self.critics.iter().zip(&self.critic_targets).enumerate() {
            p.extend(c.named_parameters(&format!("critic{i}")));
            p.extend(t.named_parameters(&format!("critic_target{i}")));
        }
        p.push(("log_alpha".into(), self.log_alpha.shallow_clone()));
        p
    }

    /// Every parameter (online, target, log alpha) by name, as copies.
    pub fn parameter_values(&self) -> Vec<(String, Vec<f32>)> {
        named_values(self.named_parameters())
    }

    /// Sections `<prefix>/learner`, `<prefix>/networks`, `<prefix>/{actor,critic,alpha}_optimizer`.
    pub fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        let state = SavedState {
            config: self.cfg.clone(),
            dims: (self.obs_dim, self.goal_dim, self.action_dim),
            updates: self.updates,
            explore_rng: self.explore_rng.clone(),
            update_rng: self.update_rng.clone(),
        };
        save_learner(ck, prefix, &state, &self.named_parameters());
        self.actor_opt
            .save(ck, &format!("{prefix}/actor_optimizer"));
        self.critic_opt
            .save(ck, &format!("{prefix}/critic_optimizer"));
        self.alpha_opt
            .save(ck, &format!("{prefix}/alpha_optimizer"));
    }

    /// Restores what [`Sac::save`] wrote; the architecture must match. Nothing changes on error.
    pub fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        let arch = |d: (usize, usize, usize), c: &SacConfig| {
            format!(
                "(obs, goal, action) {d:?}, net_arch {:?}, {} critics",
                c.net_arch, c.n_critics
            )
        };
        let ours = arch((self.obs_dim, self.goal_dim, self.action_dim), &self.cfg);
        let mut params = self.named_parameters();
        let opts = (
            &mut self.actor_opt,
            &mut self.critic_opt,
            &mut self.alpha_opt,
        );
        let saved: SavedState = load_learner(
            ck,
            prefix,
            Arch {
                label: "",
                ours,
                of_saved: |s: &SavedState| arch(s.dims, &s.config),
            },
            &mut params,
            |ck| {
                load_optimizers(
                    ck,
                    &mut [
                        (opts.0, format!("{prefix}/actor_optimizer")),
                        (opts.1, format!("{prefix}/critic_optimizer")),
                        (opts.2, format!("{prefix}/alpha_optimizer")),
                    ],
                )
            },
        )?;
        self.updates = saved.updates;
        self.explore_rng = saved.explore_rng;
        self.update_rng = saved.update_rng;
        Ok(())
    }
}

impl OffPolicyLearner for Sac {
    fn act(&mut self, input: &[f32], explore: bool, _episode: u64, env_steps: u64) -> Vec<f32> {
        Sac::act(self, input, explore, env_steps)
    }

    fn update(&mut self, batch: &Batch) -> anyhow::Result<LearnerUpdate> {
        Ok(Sac::update(self, batch)?)
    }

    /// The entropy coefficient alpha.
    fn exploration(&self, _episode: u64, _env_steps: u64) -> f64 {
        self.ent_coef()
    }

    fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        Sac::save(self, ck, prefix)
    }

    fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        Sac::load(self, ck, prefix)
    }
}
