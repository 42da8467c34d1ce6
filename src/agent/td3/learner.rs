//! The TD3 learner: actor, critics, their targets and optimizers, and its update.

use super::config::Td3Config;
use crate::agent::batch::{row, BatchError, BatchTensors};
use crate::agent::hyperparameters::{bad, check_at_least, HyperError, Hyperparameters};
use crate::agent::nn::gaussian::{normal_tensor, standard_normal};
use crate::agent::nn::layers::{gradient_buffers, Workspace};
use crate::agent::nn::nets::{
    flatten_parameters, named_values, polyak_update_flat, to_vec, Init, Mlp,
};
use crate::agent::nn::optim::Adam;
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
    config: Td3Config,
    dims: (usize, usize, usize),
    updates: u64,
    explore_rng: Rng,
    noise_rng: Rng,
}

/// The TD3 learner: actor, critics, their targets and optimizers, random streams, counters.
#[derive(Debug)]
pub struct Td3 {
    cfg: Td3Config,
    obs_dim: usize,
    goal_dim: usize,
    action_dim: usize,
    actor: Mlp,
    actor_target: Mlp,
    critics: Vec<Mlp>,
    critic_targets: Vec<Mlp>,
    actor_opt: Adam,
    critic_opt: Adam,
    /// The parameters of actor, critics (all in one) and targets, as flat tensors that the
    /// networks' weights and biases are views of: one pass per optimizer or Polyak step.
    flat: FlatParams,
    /// Gradient buffers of the critics' parameters, written by the hand-written backward.
    critic_grads: Vec<Tensor>,
    /// Reused layer buffers of the critics' and the target critics' passes.
    critic_work: Vec<Workspace>,
    target_work: Vec<Workspace>,
    explore_rng: Rng,
    noise_rng: Rng,
    updates: u64,
}

#[derive(Debug)]
struct FlatParams {
    actor: Tensor,
    actor_target: Tensor,
    critics: Tensor,
    critic_targets: Tensor,
}

impl Td3 {
    /// Networks from the run seed (stream `td3/init`: 0 actor, 1.. critics), targets = copies.
    pub fn new(
        cfg: Td3Config,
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
        let mut actor = Mlp::new(
            &sizes(input, action_dim),
            |_| Init::TorchDefault,
            &mut stream(seed, "td3/init", 0),
        );
        let mut critics: Vec<Mlp> = (0..cfg.n_critics)
            .map(|i| {
                Mlp::new(
                    &sizes(input + action_dim, 1),
                    |_| Init::TorchDefault,
                    &mut stream(seed, "td3/init", 1 + i as u64),
                )
            })
            .collect();
        let mut actor_target = actor.frozen_copy();
        let mut critic_targets: Vec<Mlp> = critics.iter().map(Mlp::frozen_copy).collect();
        let flat = FlatParams {
            actor: flatten_parameters(&mut [&mut actor]),
            actor_target: flatten_parameters(&mut [&mut actor_target]),
            critics: flatten_parameters(&mut critics.iter_mut().collect::<Vec<_>>()),
            critic_targets: flatten_parameters(&mut critic_targets.iter_mut().collect::<Vec<_>>()),
        };
        let adam = |flat: &Tensor, params: Vec<Tensor>| {
            Adam::over_flat(flat, params, cfg.lr, 0.9, 0.999, cfg.adam_eps)
        };
        let critic_grads = critics.iter().flat_map(gradient_buffers).collect();
        let actor_opt = adam(&flat.actor, actor.parameters());
        let critic_opt = adam(
            &flat.critics,
            critics.iter().flat_map(Mlp::parameters).collect(),
        );
        Ok(Td3 {
            obs_dim,
            goal_dim,
            action_dim,
            actor,
            actor_target,
            critics,
            critic_targets,
            actor_opt,
            critic_opt,
            flat,
            critic_grads,
            critic_work: workspaces(cfg.n_critics),
            target_work: workspaces(cfg.n_critics),
            explore_rng: stream(seed, "td3/explore", 0),
            noise_rng: stream(seed, "td3/target_noise", 0),
            updates: 0,
            cfg,
        })
    }

    pub fn config(&self) -> &Td3Config {
        &self.cfg
    }

    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.goal_dim
    }

    /// Gradient steps of the critics so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// pi(input) for one input (observation ++ desired goal); draws no random numbers.
    pub fn greedy_action(&self, input: &[f32]) -> Vec<f32> {
        assert_eq!(
            input.len(),
            self.input_dim(),
            "td3: input must be observation ++ desired goal"
        );
        to_vec(&tch::no_grad(|| self.actor.forward(&row(input)).tanh()))
    }

    /// Uniform random while `env_steps < learning_starts`, then pi(input) plus clipped
    /// Gaussian noise; without `explore`, pi(input).
    pub fn act(&mut self, input: &[f32], explore: bool, env_steps: u64) -> Vec<f32> {
        if explore && env_steps < self.cfg.learning_starts as u64 {
            return uniform_action(&mut self.explore_rng, self.action_dim);
        }
        let mut a = self.greedy_action(input);
        if explore && self.cfg.exploration_noise > 0.0 {
            let std = self.cfg.exploration_noise;
            for x in &mut a {
                *x = (f64::from(*x) + std * standard_normal(&mut self.explore_rng)).clamp(-1.0, 1.0)
                    as f32;
            }
        }
        a
    }

    /// The exploration in effect: 1 during the uniform warm-up, else the noise std.
    pub fn exploration_value(&self, env_steps: u64) -> f64 {
        if env_steps < self.cfg.learning_starts as u64 {
            1.0
        } else {
            self.cfg.exploration_noise
        }
    }

    /// Target policy smoothing noise for `rows` actions: N(0, sigma^2) clipped to [-c, c].
    pub fn smoothing_noise(&mut self, rows: usize) -> Tensor {
        let c = self.cfg.target_noise_clip;
        (normal_tensor(&mut self.noise_rng, rows, self.action_dim) * self.cfg.target_policy_noise)
            .clamp(-c, c)
    }

    /// The smoothed target actions clip(pi'(x') + noise, -1, 1) for rows `x_next`.
    pub fn target_actions(&mut self, x_next: &Tensor) -> Tensor {
        let noise = self.smoothing_noise(x_next.size()[0] as usize);
        tch::no_grad(|| (self.actor_target.forward(x_next).tanh() + noise).clamp(-1.0, 1.0))
    }

    /// One critic update on `batch`; every `policy_delay`-th one also updates the actor and
    /// moves the targets. The loss is the critics' (summed over critics).
    pub fn update(&mut self, batch: &Batch) -> Result<LearnerUpdate, BatchError> {
        let dims = (self.obs_dim, self.goal_dim, self.action_dim);
        let bt = BatchTensors::new("td3", batch, dims)?;
        self.updates += 1;
        let a_next = self.target_actions(&bt.x_next);
        let y = tch::no_grad(|| {
            let q_next = min_q_with(
                &self.critic_targets,
                &bt.x_next,
                &a_next,
                &mut self.target_work,
            );
            &bt.reward + (1.0 - &bt.done) * q_next * self.cfg.gamma
        });
        let xa = Tensor::cat(&[&bt.x, &bt.action], 1);
        let (critic_loss, q1) = critic_loss_and_gradients(
            &self.critics,
            &xa,
            &y,
            &bt,
            1.0,
            &self.critic_grads,
            &mut self.critic_work,
        );
        self.critic_opt.step_with(&[self
            .critic_grads
            .iter()
            .map(Tensor::shallow_clone)
            .collect()]);

        if self.updates.is_multiple_of(self.cfg.policy_delay as u64) {
            // Actor loss -mean Q_1(x, pi(x)): its gradient with respect to pi by hand through
            // Q_1 (input gradients only; SB3 also computes Q_1's weight gradients and drops
            // them), then autograd through the actor from sum(pi * dL/dpi).
            let pi = self.actor.forward(&bt.x).tanh();
            let (_, d_pi) = neg_mean_min_q_and_action_gradient(&self.critics[..1], &bt.x, &pi);
            let surrogate = (&pi * &d_pi).sum(Kind::Float);
            let grads = Tensor::run_backward(&[&surrogate], &self.actor.parameters(), false, false);
            self.actor_opt.step_with(&[grads]);
            polyak_update_flat(&self.flat.critic_targets, &self.flat.critics, self.cfg.tau);
            polyak_update_flat(&self.flat.actor_target, &self.flat.actor, self.cfg.tau);
        }
        Ok(LearnerUpdate {
            loss: critic_loss.double_value(&[]),
            td_errors: to_vec(&(&q1 - &y).abs()),
            diagnostics: vec![("mean_q", q1.mean(Kind::Float).double_value(&[]))],
        })
    }

    /// Layer multiply-adds of one update on `batch` transitions, averaged over `policy_delay`
    /// updates (a backward pass counted as twice its forward).
    pub fn update_macs(&self, batch: usize) -> f64 {
        let fa = self.actor.forward_macs(batch) as f64;
        let fc = self.critics[0].forward_macs(batch) as f64;
        let n = self.critics.len() as f64;
        // Target actor and critics forward, then critics forward and backward.
        let critic_step = fa + n * fc + 3.0 * n * fc;
        // Actor forward, Q_1 forward, backward through both (Q_1's input gradient only).
        let actor_step = 3.0 * fa + 2.0 * fc;
        critic_step + actor_step / self.cfg.policy_delay as f64
    }

    pub fn num_parameters(&self) -> usize {
        self.actor.numel() + self.critics.iter().map(Mlp::numel).sum::<usize>()
    }

    fn named_parameters(&self) -> Vec<(String, Tensor)> {
        let mut p = self.actor.named_parameters("actor");
        p.extend(self.actor_target.named_parameters("actor_target"));
        for (i, (c, t)) in self.critics.iter().zip(&self.critic_targets).enumerate() {
            p.extend(c.named_parameters(&format!("critic{i}")));
            p.extend(t.named_parameters(&format!("critic_target{i}")));
        }
        p
    }

    /// Every parameter of every network (online and target) by name, as copies.
    pub fn parameter_values(&self) -> Vec<(String, Vec<f32>)> {
        named_values(self.named_parameters())
    }

    /// Sections `<prefix>/learner`, `<prefix>/networks`, `<prefix>/{actor,critic}_optimizer`.
    pub fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        let state = SavedState {
            config: self.cfg.clone(),
            dims: (self.obs_dim, self.goal_dim, self.action_dim),
            updates: self.updates,
            explore_rng: self.explore_rng.clone(),
            noise_rng: self.noise_rng.clone(),
        };
        save_learner(ck, prefix, &state, &self.named_parameters());
        self.actor_opt
            .save(ck, &format!("{prefix}/actor_optimizer"));
        self.critic_opt
            .save(ck, &format!("{prefix}/critic_optimizer"));
    }

    /// Restores what [`Td3::save`] wrote; the architecture must match. Nothing changes on error.
    pub fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        let arch = |d: (usize, usize, usize), c: &Td3Config| {
            format!(
                "(obs, goal, action) {d:?}, net_arch {:?}, {} critics",
                c.net_arch, c.n_critics
            )
        };
        let ours = arch((self.obs_dim, self.goal_dim, self.action_dim), &self.cfg);
        let mut params = self.named_parameters();
        let (actor_opt, critic_opt) = (&mut self.actor_opt, &mut self.critic_opt);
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
                        (actor_opt, format!("{prefix}/actor_optimizer")),
                        (critic_opt, format!("{prefix}/critic_optimizer")),
                    ],
                )
            },
        )?;
        self.updates = saved.updates;
        self.explore_rng = saved.explore_rng;
        self.noise_rng = saved.noise_rng;
        Ok(())
    }
}

impl OffPolicyLearner for Td3 {
    fn act(&mut self, input: &[f32], explore: bool, _episode: u64, env_steps: u64) -> Vec<f32> {
        Td3::act(self, input, explore, env_steps)
    }

    fn update(&mut self, batch: &Batch) -> anyhow::Result<LearnerUpdate> {
        Ok(Td3::update(self, batch)?)
    }

    fn exploration(&self, _episode: u64, env_steps: u64) -> f64 {
        self.exploration_value(env_steps)
    }

    fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        Td3::save(self, ck, prefix)
    }

    fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        Td3::load(self, ck, prefix)
    }
}
