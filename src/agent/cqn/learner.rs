//! The CQN learner: online and target coarse-to-fine Q-networks, AdamW, the greedy descent over
//! the levels and its update.

use super::config::{Aggregation, CqnConfig, Exploration};
use super::descent::Levels;
use super::network::{Bins, C2fNet};
use super::passes::{self, Workspace};
use super::td;
use crate::agent::batch::{row, BatchError, BatchTensors};
use crate::agent::hyperparameters::{bad, check_at_least, HyperError, Hyperparameters};
use crate::agent::nn::gaussian::standard_normal;
use crate::agent::nn::nets::{named_values, polyak_tensor, to_vec};
use crate::agent::nn::optim::{AdamW, ParamGroup};
use crate::agent::off_policy::{LearnerUpdate, OffPolicyLearner};
use crate::agent::saved::{load_learner, save_learner, Arch};
use crate::buffer::Batch;
use crate::rng::{stream, Rng};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

#[derive(Debug, Serialize, Deserialize)]
struct SavedState {
    config: CqnConfig,
    dims: (usize, usize, usize),
    updates: u64,
    explore_rng: Rng,
}

/// The CQN learner: online and target Q-networks, AdamW, the exploration stream, counters.
#[derive(Debug)]
pub struct Cqn {
    cfg: CqnConfig,
    bins: Bins,
    obs_dim: usize,
    goal_dim: usize,
    action_dim: usize,
    online: C2fNet,
    target: C2fNet,
    opt: AdamW,
    /// The online net's gradients (one optimizer group).
    grads: Vec<Vec<Tensor>>,
    work: Work,
    explore_rng: Rng,
    updates: u64,
}

/// The update's passes' buffers and their input rows: the greedy descent at s', the target
/// net's values, and the online net's recorded pass; and the loss's gradient by bin.
#[derive(Debug, Default)]
struct Work {
    descend: Workspace,
    target: Workspace,
    online: Workspace,
    descend_rows: Option<Tensor>,
    target_rows: Option<Tensor>,
    online_rows: Option<Tensor>,
    d_q: Option<Tensor>,
}

impl Cqn {
    /// The online net from the run seed (stream `cqn/init`), the target a copy.
    pub fn new(
        cfg: CqnConfig,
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
        let input = obs_dim + goal_dim + action_dim + cfg.levels;
        let online = C2fNet::new(input, action_dim, &cfg, &mut stream(seed, "cqn/init", 0));
        let target = online.frozen_copy();
        let opt = AdamW::new(
            vec![ParamGroup::new(online.parameters(), cfg.lr)],
            0.9,
            0.999,
            cfg.adam_eps,
            cfg.weight_decay,
        );
        Ok(Cqn {
            bins: Bins {
                levels: cfg.levels,
                bins: cfg.bins,
                values: cfg.bin_values,
            },
            obs_dim,
            goal_dim,
            action_dim,
            grads: vec![passes::gradient_buffers(&online)],
            online,
            target,
            opt,
            work: Work::default(),
            explore_rng: stream(seed, "cqn/explore", 0),
            updates: 0,
            cfg,
        })
    }

    pub fn config(&self) -> &CqnConfig {
        &self.cfg
    }

    pub fn bins(&self) -> Bins {
        self.bins
    }

    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.goal_dim
    }

    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The level rows' layout.
    fn levels(&self) -> Levels {
        Levels {
            levels: self.cfg.levels,
            bins: self.cfg.bins,
            action_dim: self.action_dim,
        }
    }

    /// The greedy action for one input (observation ++ desired goal); draws nothing.
    pub fn greedy_action(&self, input: &[f32]) -> Vec<f32> {
        assert_eq!(
            input.len(),
            self.input_dim(),
            "cqn: input must be observation ++ desired goal"
        );
        let ws = &mut Workspace::default();
        let idx = self
            .levels()
            .descend(&self.online, &row(input), &mut None, ws)
            .idx;
        let (l, d) = (self.cfg.levels, self.action_dim);
        (0..d)
            .map(|j| {
                let per_level: Vec<usize> = (0..l).map(|k| idx[k * d + j]).collect();
                self.bins.decode(&per_level)
            })
            .collect()
    }

    /// Uniform random (snapped) while `env_steps < learning_starts`, then the greedy action
    /// with the configured exploration, snapped to its bins; without `explore`, greedy.
    pub fn act(&mut self, input: &[f32], explore: bool, env_steps: u64) -> Vec<f32> {
        if explore && env_steps < self.cfg.learning_starts as u64 {
            return (0..self.action_dim)
                .map(|_| self.bins.snap(self.explore_rng.gen_range(-1.0f32..=1.0)))
                .collect();
        }
        let mut a = self.greedy_action(input);
        if !explore {
            return a;
        }
        match self.cfg.exploration {
            Exploration::Gaussian => {
                let std = self.cfg.exploration_std;
                for x in &mut a {
                    let noisy = f64::from(*x) + std * standard_normal(&mut self.explore_rng);
                    *x = self.bins.snap(noisy.clamp(-1.0, 1.0) as f32);
                }
            }
            Exploration::Epsilon => {
                for x in &mut a {
                    if self.explore_rng.gen::<f64>() < self.cfg.epsilon {
                        *x = self.bins.snap(self.explore_rng.gen_range(-1.0f32..=1.0));
                    }
                }
            }
        }
        a
    }

    /// 1 during the uniform warm-up, then the noise std or epsilon.
    pub fn exploration_value(&self, env_steps: u64) -> f64 {
        if env_steps < self.cfg.learning_starts as u64 {
            1.0
        } else {
            match self.cfg.exploration {
                Exploration::Gaussian => self.cfg.exploration_std,
                Exploration::Epsilon => self.cfg.epsilon,
            }
        }
    }

    /// Bins and interval centres [L, B, D] of the batch's actions.
    fn encode_actions(&self, actions: &[f32], n: usize) -> (Vec<usize>, Vec<f32>) {
        let (l, d) = (self.cfg.levels, self.action_dim);
        let mut idx = vec![0; l * n * d];
        let mut centres = vec![0f32; l * n * d];
        for i in 0..n {
            for j in 0..d {
                self.bins.visit(actions[i * d + j], |k, bin, centre| {
                    idx[(k * n + i) * d + j] = bin;
                    centres[(k * n + i) * d + j] = centre;
                });
            }
        }
        (idx, centres)
    }

    /// Entries a transition and level has in the loss: D (cqn) or 1 (mean).
    fn per_level(&self) -> usize {
        match self.cfg.aggregation {
            Aggregation::Cqn => self.action_dim,
            Aggregation::Mean => 1,
        }
    }

    /// `q` [L, B, D] as the loss takes it: itself (cqn) or its mean over D (LibTorch's).
    fn aggregate(&self, q: Vec<f32>, n: usize) -> Vec<f32> {
        match self.cfg.aggregation {
            Aggregation::Cqn => q,
            Aggregation::Mean => {
                let shape = [self.cfg.levels as i64, n as i64, self.action_dim as i64];
                let t = Tensor::of_slice(&q).reshape(&shape);
                to_vec(&t.mean_dim(Some(&[-1i64][..]), false, Kind::Float))
            }
        }
    }

    /// Per transition [B]: the mean of `v` [L, B, per] over levels (and dimensions).
    fn per_row(&self, v: &[f32], n: usize) -> Tensor {
        let (l, t) = (self.cfg.levels as i64, Tensor::of_slice(v));
        match self.cfg.aggregation {
            Aggregation::Cqn => t.reshape(&[l, n as i64, self.action_dim as i64]).mean_dim(
                Some(&[0i64, 2][..]),
                false,
                Kind::Float,
            ),
            Aggregation::Mean => {
                t.reshape(&[l, n as i64])
                    .mean_dim(Some(&[0i64][..]), false, Kind::Float)
            }
        }
    }

    /// The targets y [L, B, per] of a batch under discounts `disc` [B].
    fn targets(&self, batch: &Batch, bt: &BatchTensors, disc: &[f32], work: &mut Work) -> Vec<f32> {
        let lv = self.levels();
        let x = &bt.x_next;
        let q_next = if self.cfg.double_q {
            let a = lv.descend(&self.online, x, &mut work.descend_rows, &mut work.descend);
            let at = (&a.centres[..], &a.idx[..]);
            lv.chosen_q(&self.target, x, at, &mut work.target_rows, &mut work.target)
        } else {
            lv.descend(&self.target, x, &mut work.target_rows, &mut work.target)
                .q
        };
        let q_next = self.aggregate(q_next, bt.size);
        td::targets(
            (&batch.reward, &batch.done, disc),
            &q_next,
            self.per_level(),
        )
    }

    /// The target net moves by tau towards the online net (tau 1: a copy).
    fn move_target(&self) {
        let tau = self.cfg.tau;
        tch::no_grad(|| {
            for (mut t, s) in self
                .target
                .parameters()
                .into_iter()
                .zip(self.online.parameters())
            {
                if tau == 1.0 {
                    t.copy_(&s);
                } else {
                    polyak_tensor(&t, &s, tau);
                }
            }
        });
    }

    /// One gradient step on a one-step batch (bootstrap discount gamma).
    pub fn update(&mut self, batch: &Batch) -> Result<LearnerUpdate, BatchError> {
        self.update_with(batch, None)
    }

    /// One gradient step; `discount[i]` replaces gamma for row i (n-step batches).
    pub fn update_with(
        &mut self,
        batch: &Batch,
        discount: Option<&[f32]>,
    ) -> Result<LearnerUpdate, BatchError> {
        let dims = (self.obs_dim, self.goal_dim, self.action_dim);
        let bt = BatchTensors::new("cqn", batch, dims)?;
        let disc = match discount {
            Some(d) if d.len() != bt.size => {
                return Err(BatchError {
                    learner: "cqn",
                    reason: format!("{} discounts for {} transitions", d.len(), bt.size),
                })
            }
            Some(d) => d.to_vec(),
            None => vec![self.cfg.gamma as f32; bt.size],
        };
        let mut work = std::mem::take(&mut self.work);
        let _guard = tch::no_grad_guard();
        let n = bt.size;
        let y = self.targets(batch, &bt, &disc, &mut work);
        let (idx, centres) = self.encode_actions(&batch.action, n);
        let lv = self.levels();
        let rows = lv.rows(&bt.x, &centres, 0, &mut work.online_rows);
        let q_all = passes::forward(&self.online, &rows, &mut work.online, true);
        let q = self.aggregate(lv.pick(&q_all, &idx), n);
        let err: Vec<f32> = q.iter().zip(&y).map(|(&q, &y)| q - y).collect();
        let delta = self.cfg.huber_delta as f32;
        let (elementwise, slope) = td::loss_and_slope(self.cfg.loss, delta, &err);
        let per_transition = self.per_row(&elementwise, n);
        let loss = match &bt.weights {
            Some(w) => (per_transition * w).mean(Kind::Float),
            None => per_transition.mean(Kind::Float),
        };
        // d loss / d err = w_i slope / (N L D) (cqn) or / (N L) (mean, then / D to each Q).
        let per = self.per_level();
        let terms = self.cfg.levels * per * n;
        let weights = bt.weights.is_some().then_some(&batch.weights[..]);
        let d_q = td::gradient(&slope, (weights, terms), (n, per, self.action_dim));
        let d_all = lv.scatter(&d_q, &idx, &mut work.d_q);
        passes::backward(
            &self.online,
            &rows,
            &mut work.online,
            &d_all,
            &self.grads[0],
        );
        self.opt.step_with(&self.grads);
        self.work = work;
        self.updates += 1;
        if self
            .updates
            .is_multiple_of(self.cfg.target_update_every as u64)
        {
            self.move_target();
        }
        Ok(LearnerUpdate {
            loss: loss.double_value(&[]),
            td_errors: to_vec(&self.per_row(&err.iter().map(|e| e.abs()).collect::<Vec<_>>(), n)),
            diagnostics: Vec::new(),
        })
    }

    /// Linear-layer multiply-adds of one update on `batch` transitions (a backward pass counted
    /// as twice its forward): the greedy descent at s', the target's values (double Q), and
    /// the online forward and backward, each over every level.
    pub fn update_macs(&self, batch: usize) -> f64 {
        let per_level = batch as f64 * self.online.row_macs() * self.cfg.levels as f64;
        let target = if self.cfg.double_q { 2.0 } else { 1.0 };
        (target + 3.0) * per_level
    }

    pub fn num_parameters(&self) -> usize {
        self.online.numel()
    }

    fn named_parameters(&self) -> Vec<(String, Tensor)> {
        let mut p = self.online.named_parameters("online");
        p.extend(self.target.named_parameters("target"));
        p
    }

    /// Every parameter (online and target) by name, as copies.
    pub fn parameter_values(&self) -> Vec<(String, Vec<f32>)> {
        named_values(self.named_parameters())
    }

    /// Sections `<prefix>/learner`, `<prefix>/networks`, `<prefix>/optimizer`.
    pub fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        let state = SavedState {
            config: self.cfg.clone(),
            dims: (self.obs_dim, self.goal_dim, self.action_dim),
            updates: self.updates,
            explore_rng: self.explore_rng.clone(),
        };
        save_learner(ck, prefix, &state, &self.named_parameters());
        self.opt.save(ck, &format!("{prefix}/optimizer"));
    }

    /// Restores what [`Cqn::save`] wrote; the architecture must match. Nothing changes on error.
    pub fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        let arch = |d: (usize, usize, usize), c: &CqnConfig| {
            format!(
                "(obs, goal, action) {d:?}, hidden {:?}, levels {}, bins {}, layer_norm {}, \
                 dueling {}",
                c.hidden, c.levels, c.bins, c.layer_norm, c.dueling
            )
        };
        let ours = arch((self.obs_dim, self.goal_dim, self.action_dim), &self.cfg);
        let mut params = self.named_parameters();
        let opt = &mut self.opt;
        // The optimizer checks everything before it changes anything.
        let saved: SavedState = load_learner(
            ck,
            prefix,
            Arch {
                label: "",
                ours,
                of_saved: |s: &SavedState| arch(s.dims, &s.config),
            },
            &mut params,
            |ck| opt.load(ck, &format!("{prefix}/optimizer")),
        )?;
        self.updates = saved.updates;
        self.explore_rng = saved.explore_rng;
        Ok(())
    }
}

impl OffPolicyLearner for Cqn {
    fn act(&mut self, input: &[f32], explore: bool, _episode: u64, env_steps: u64) -> Vec<f32> {
        Cqn::act(self, input, explore, env_steps)
    }

    fn update(&mut self, batch: &Batch) -> anyhow::Result<LearnerUpdate> {
        Ok(Cqn::update(self, batch)?)
    }

    fn update_discounted(
        &mut self,
        batch: &Batch,
        discount: &[f32],
    ) -> anyhow::Result<LearnerUpdate> {
        Ok(self.update_with(batch, Some(discount))?)
    }

    fn exploration(&self, _episode: u64, env_steps: u64) -> f64 {
        self.exploration_value(env_steps)
    }

    fn save(&self, ck: &mut Checkpoint, prefix: &str) {
        Cqn::save(self, ck, prefix)
    }

    fn load(&mut self, ck: &Checkpoint, prefix: &str) -> Result<(), CheckpointError> {
        Cqn::load(self, ck, prefix)
    }
}

#[cfg(test)]
mod tests;
