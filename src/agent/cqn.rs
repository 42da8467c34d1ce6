//! Coarse-to-fine Q-Network (Seo, Uruç and James, "Continuous Control with Coarse-to-fine
//! Reinforcement Learning", CoRL 2024) with a DecQN setting (Seyde et al., "Solving Continuous
//! Control via Q-learning", ICLR 2023), on the shared off-policy loop of [`super::off_policy`].
//!
//! Actions. Each of the D action dimensions is split into `bins` equal intervals of [-1, 1]; at
//! level l the network picks one interval per dimension and level l + 1 splits that interval
//! again (`levels` zoom levels). The action is the centre of the last interval. `bin_values:
//! grid` (one level only) instead maps bin b to -1 + 2 b / (bins - 1): two bins are DecQN's
//! bang-bang {-1, 1}.
//!
//! Network. One MLP on x ++ prev ++ onehot(l), where x is observation ++ desired goal and prev
//! the centre of the level's interval, with LayerNorm and SiLU after each hidden layer, outputs
//! Q_{l,d}(s, b) for every dimension d and bin b (orthogonal init, zero head, as the reference
//! `younggyoseo/CQN-AS` `dmc_src/cqn_state.py`). Dueling: Q = V_d + A_{d,b} - mean_b A_{d,b}.
//! The greedy action takes, level by level, the best bin of every dimension.
//!
//! Targets (a' the greedy action at s' of the online net when `double_q`, else of the target
//! net; m the steps of an n-step return, see [`crate::buffer::ReplayBuffer::sample_n_step_into`]):
//! - `aggregation: cqn` (CQN): every level and dimension bootstraps on its own,
//!   y_{l,d} = R + gamma^m (1 - done) Q'_{l,d}(s', a'_{l,d}), loss mean over l, d.
//! - `aggregation: mean` (DecQN): Q_l(s, a) = mean_d Q_{l,d}(s, a_{l,d}),
//!   y_l = R + gamma^m (1 - done) mean_d Q'_{l,d}(s', a'_{l,d}), loss mean over l.
//!
//! Loss MSE or Huber, IS-weighted per transition with PER; PER's |TD error| is the mean over
//! levels and dimensions of |Q - y|. AdamW; targets move by Polyak averaging with `tau` every
//! `target_update_every` gradient steps (tau 1: a hard copy). Exploration: uniform random
//! actions for the first `learning_starts` env steps, then the greedy action plus N(0, std^2)
//! (CQN) or, per dimension with probability epsilon, a uniform random value (DecQN); the
//! executed action is snapped to its bin (as the reference does), so replayed actions encode
//! back to the bins that produced them.

use super::batch::{row, BatchError, BatchTensors};
use super::hyperparameters::{
    bad, check_at_least, check_fraction, check_non_negative, check_positive, check_unit,
    check_widths,
};
use super::gaussian::standard_normal;
use super::nets::{named_values, to_vec, Init, Linear};
use super::off_policy::{
    parse_off_policy, resolve_off_policy, LearnerUpdate, OffPolicyAgent, OffPolicyLearner,
    UpdateSchedule,
};
use super::optim::{AdamW, ParamGroup};
use super::saved::{load_learner, save_learner, Arch};
use super::{Agent, BuildContext, HyperError, Hyperparameters, RunLength};
use crate::buffer::Batch;
use crate::experiment::checkpoint::{Checkpoint, CheckpointError};
use crate::rng::{stream, Rng};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// Replay capacity unless `buffer.capacity` says otherwise (CQN's RLBench config: 1e6).
pub const DEFAULT_CAPACITY: usize = 1_000_000;

/// Which paper's defaults fill the keys a run does not set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    Cqn,
    Decqn,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregation {
    /// Every level and dimension bootstraps on its own (CQN).
    Cqn,
    /// Q is the mean over dimensions (DecQN).
    Mean,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    Mse,
    Huber,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exploration {
    Gaussian,
    Epsilon,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BinValues {
    /// Bins are intervals; the action is the centre of the last level's interval (CQN).
    Intervals,
    /// One level; bin b is the value -1 + 2 b / (bins - 1) (DecQN's bang-bang for 2 bins).
    Grid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    Silu,
    Relu,
}

/// CQN / DecQN hyperparameters; `preset` picks whose defaults the other keys take (the README
/// lists them with their sources).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CqnConfig {
    pub preset: Preset,
    pub levels: usize,
    pub bins: usize,
    pub bin_values: BinValues,
    pub aggregation: Aggregation,
    pub hidden: Vec<usize>,
    pub layer_norm: bool,
    pub activation: Activation,
    pub dueling: bool,
    pub lr: f64,
    /// AdamW's decoupled weight decay (0: Adam).
    pub weight_decay: f64,
    pub adam_eps: f64,
    pub gamma: f64,
    pub n_step: usize,
    pub double_q: bool,
    pub loss: Loss,
    pub huber_delta: f64,
    /// Polyak coefficient of the target update (1: copy).
    pub tau: f64,
    /// The target moves every this many gradient steps.
    pub target_update_every: usize,
    pub batch_size: usize,
    /// Uniform random actions for this many env steps; updates start once the buffer holds
    /// this many transitions.
    pub learning_starts: usize,
    /// Every `train_freq` env steps, `gradient_steps` updates.
    pub train_freq: usize,
    pub gradient_steps: usize,
    pub exploration: Exploration,
    /// Std of the Gaussian exploration noise.
    pub exploration_std: f64,
    /// Per-dimension probability of a random action value.
    pub epsilon: f64,
}

impl CqnConfig {
    /// The defaults of `preset`.
    pub fn preset(preset: Preset) -> CqnConfig {
        let cqn = CqnConfig {
            preset: Preset::Cqn,
            levels: 3,
            bins: 5,
            bin_values: BinValues::Intervals,
            aggregation: Aggregation::Cqn,
            hidden: vec![512, 512],
            layer_norm: true,
            activation: Activation::Silu,
            dueling: false,
            lr: 5e-5,
            weight_decay: 0.1,
            adam_eps: 1e-8,
            gamma: 0.99,
            n_step: 1,
            double_q: true,
            loss: Loss::Mse,
            huber_delta: 1.0,
            tau: 0.02,
            target_update_every: 1,
            batch_size: 256,
            learning_starts: 2000,
            train_freq: 1,
            gradient_steps: 1,
            exploration: Exploration::Gaussian,
            exploration_std: 0.01,
            epsilon: 0.1,
        };
        match preset {
            Preset::Cqn => cqn,
            Preset::Decqn => CqnConfig {
                preset: Preset::Decqn,
                levels: 1,
                bins: 2,
                bin_values: BinValues::Grid,
                aggregation: Aggregation::Mean,
                lr: 1e-4,
                weight_decay: 0.0,
                n_step: 3,
                loss: Loss::Huber,
                tau: 1.0,
                target_update_every: 100,
                exploration: Exploration::Epsilon,
                ..cqn
            },
        }
    }
}

impl Default for CqnConfig {
    fn default() -> Self {
        CqnConfig::preset(Preset::Cqn)
    }
}

impl Hyperparameters for CqnConfig {
    fn validate(&self) -> Result<(), HyperError> {
        check_at_least("levels", self.levels, 1)?;
        check_at_least("bins", self.bins, 2)?;
        if self.bin_values == BinValues::Grid && self.levels != 1 {
            return Err(bad(
                "bin_values",
                format!("grid needs levels: 1, got levels: {}", self.levels),
            ));
        }
        if self
            .bins
            .checked_pow(self.levels as u32)
            .is_none_or(|c| c > 1 << 24)
        {
            return Err(bad(
                "levels",
                format!(
                    "bins^levels = {}^{} cells per dimension is beyond f32 resolution",
                    self.bins, self.levels
                ),
            ));
        }
        check_widths("hidden", &self.hidden)?;
        check_positive("lr", self.lr)?;
        check_non_negative("weight_decay", self.weight_decay)?;
        if self.lr * self.weight_decay >= 1.0 {
            return Err(bad(
                "weight_decay",
                format!(
                    "lr * weight_decay must be below 1, got {}",
                    self.lr * self.weight_decay
                ),
            ));
        }
        check_positive("adam_eps", self.adam_eps)?;
        check_fraction("gamma", self.gamma)?;
        check_at_least("n_step", self.n_step, 1)?;
        check_positive("huber_delta", self.huber_delta)?;
        check_fraction("tau", self.tau)?;
        check_at_least("target_update_every", self.target_update_every, 1)?;
        check_at_least("batch_size", self.batch_size, 1)?;
        check_at_least("train_freq", self.train_freq, 1)?;
        check_non_negative("exploration_std", self.exploration_std)?;
        check_unit("epsilon", self.epsilon)?;
        Ok(())
    }
}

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

    /// Bin indices, one per level, of the value `a` in [-1, 1].
    pub fn encode(&self, a: f32) -> Vec<usize> {
        let top = (self.bins - 1) as f32;
        if self.values == BinValues::Grid {
            return vec![((a + 1.0) * top / 2.0).round().clamp(0.0, top) as usize];
        }
        let (mut low, mut high) = (-1.0f32, 1.0f32);
        (0..self.levels)
            .map(|_| {
                let slice = (high - low) / self.bins as f32;
                let idx = ((a - low) / slice).floor().clamp(0.0, top) as usize;
                (low, high) = self.zoom(low, high, idx);
                idx
            })
            .collect()
    }

    /// The centre of each level's interval before its pick (the network's `prev` input).
    pub fn prevs(&self, idx: &[usize]) -> Vec<f32> {
        let (mut low, mut high) = (-1.0f32, 1.0f32);
        idx.iter()
            .map(|&i| {
                let c = (low + high) / 2.0;
                (low, high) = self.zoom(low, high, i);
                c
            })
            .collect()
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
struct C2fNet {
    hidden: Vec<Linear>,
    /// (weight, bias) of the LayerNorm after each hidden layer, when used.
    norms: Vec<(Tensor, Tensor)>,
    head: Linear,
    value: Option<Linear>,
    activation: Activation,
    action_dim: usize,
    bins: usize,
}

impl C2fNet {
    fn new(input: usize, action_dim: usize, cfg: &CqnConfig, rng: &mut Rng) -> C2fNet {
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

    /// Q-values [N, D, bins] of input rows [N, in].
    fn forward(&self, x: &Tensor) -> Tensor {
        let mut h = x.shallow_clone();
        for (l, layer) in self.hidden.iter().enumerate() {
            h = layer.forward(&h);
            if let Some((w, b)) = self.norms.get(l) {
                let width = w.size()[0];
                h = h.layer_norm(&[width], Some(w), Some(b), 1e-5, false);
            }
            h = match self.activation {
                Activation::Silu => h.silu(),
                Activation::Relu => h.relu(),
            };
        }
        let (d, k) = (self.action_dim as i64, self.bins as i64);
        let adv = self.head.forward(&h).reshape(&[-1, d, k]);
        match &self.value {
            None => adv,
            Some(v) => {
                let v = v.forward(&h).reshape(&[-1, d, 1]);
                v + &adv - adv.mean_dim(Some(&[-1i64][..]), true, Kind::Float)
            }
        }
    }

    fn named_parameters(&self, prefix: &str) -> Vec<(String, Tensor)> {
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

    fn parameters(&self) -> Vec<Tensor> {
        self.named_parameters("")
            .into_iter()
            .map(|(_, t)| t)
            .collect()
    }

    fn frozen_copy(&self) -> C2fNet {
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

    fn numel(&self) -> usize {
        self.parameters().iter().map(Tensor::numel).sum()
    }

    /// Multiply-adds of the linear layers for one input row.
    fn row_macs(&self) -> f64 {
        let mut m: usize = self.hidden.iter().map(|l| l.in_dim() * l.out_dim()).sum();
        m += self.head.in_dim() * self.head.out_dim();
        if let Some(v) = &self.value {
            m += v.in_dim() * v.out_dim();
        }
        m as f64
    }
}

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
    explore_rng: Rng,
    updates: u64,
}

/// What one greedy descent over the levels found for a batch.
struct Descent {
    /// [L, B, D] chosen bins.
    idx: Tensor,
    /// Per level, [B, D] centres of the intervals the level picked from.
    prevs: Vec<Tensor>,
    /// [L, B, D] Q-values of the chosen bins.
    q: Tensor,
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
            online,
            target,
            opt,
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

    /// The network's input rows for `level`: x ++ prev ++ onehot(level).
    fn level_input(&self, x: &Tensor, prev: &Tensor, level: usize) -> Tensor {
        let n = x.size()[0];
        let levels = self.cfg.levels as i64;
        let onehot = Tensor::eye(levels, tch::kind::FLOAT_CPU)
            .get(level as i64)
            .unsqueeze(0)
            .expand(&[n, levels], false);
        Tensor::cat(&[x, prev, &onehot], 1)
    }

    /// Q-values [B, D, bins] of `net` at `level` given the interval centres `prev` [B, D].
    fn level_q(&self, net: &C2fNet, x: &Tensor, prev: &Tensor, level: usize) -> Tensor {
        net.forward(&self.level_input(x, prev, level))
    }

    /// Level by level, the best bin of every dimension under `net` (no gradients).
    fn descend(&self, net: &C2fNet, x: &Tensor) -> Descent {
        tch::no_grad(|| {
            let (n, d) = (x.size()[0], self.action_dim as i64);
            let mut low = Tensor::full(&[n, d], -1.0, tch::kind::FLOAT_CPU);
            let mut high = Tensor::full(&[n, d], 1.0, tch::kind::FLOAT_CPU);
            let (mut idxs, mut prevs, mut qs) = (Vec::new(), Vec::new(), Vec::new());
            for level in 0..self.cfg.levels {
                let prev = (&low + &high) / 2.0;
                let q = self.level_q(net, x, &prev, level);
                let (qmax, idx) = q.max_dim(-1, false);
                let slice = (&high - &low) / self.cfg.bins as f64;
                let start = &low + &slice * idx.to_kind(Kind::Float);
                low = start.clamp_min(-1.0);
                high = (start + slice).clamp_max(1.0);
                idxs.push(idx);
                prevs.push(prev);
                qs.push(qmax);
            }
            Descent {
                idx: Tensor::stack(&idxs, 0),
                prevs,
                q: Tensor::stack(&qs, 0),
            }
        })
    }

    /// Q-values [L, B, D] of `net` for the bins `idx` [L, B, D] reached through `prevs`.
    fn chosen_q(&self, net: &C2fNet, x: &Tensor, prevs: &[Tensor], idx: &Tensor) -> Tensor {
        let rows: Vec<Tensor> = prevs
            .iter()
            .enumerate()
            .map(|(l, p)| self.level_input(x, p, l))
            .collect();
        let (l, n, d) = (self.cfg.levels as i64, x.size()[0], self.action_dim as i64);
        let q = net
            .forward(&Tensor::cat(&rows, 0))
            .reshape(&[l, n, d, self.cfg.bins as i64]);
        q.gather(-1, &idx.unsqueeze(-1), false).squeeze_dim(-1)
    }

    /// The greedy action for one input (observation ++ desired goal); draws nothing.
    pub fn greedy_action(&self, input: &[f32]) -> Vec<f32> {
        assert_eq!(
            input.len(),
            self.input_dim(),
            "cqn: input must be observation ++ desired goal"
        );
        let idx = to_vec(
            &self
                .descend(&self.online, &row(input))
                .idx
                .to_kind(Kind::Float),
        );
        let (l, d) = (self.cfg.levels, self.action_dim);
        (0..d)
            .map(|j| {
                let per_level: Vec<usize> = (0..l).map(|k| idx[k * d + j] as usize).collect();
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

    /// Bins [L, B, D] and interval centres (per level [B, D]) of the batch's actions.
    fn encode_actions(&self, actions: &[f32], n: usize) -> (Tensor, Vec<Tensor>) {
        let (l, d) = (self.cfg.levels, self.action_dim);
        let mut idx = vec![0i64; l * n * d];
        let mut prev = vec![0f32; l * n * d];
        for i in 0..n {
            for j in 0..d {
                let bins = self.bins.encode(actions[i * d + j]);
                for (k, c) in self.bins.prevs(&bins).into_iter().enumerate() {
                    idx[(k * n + i) * d + j] = bins[k] as i64;
                    prev[(k * n + i) * d + j] = c;
                }
            }
        }
        let shape = [l as i64, n as i64, d as i64];
        let prev = Tensor::of_slice(&prev).reshape(&shape);
        let prevs = (0..l as i64).map(|k| prev.get(k)).collect();
        (Tensor::of_slice(&idx).reshape(&shape), prevs)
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
            Some(d) => Tensor::of_slice(d),
            None => Tensor::full(&[bt.size as i64], self.cfg.gamma, tch::kind::FLOAT_CPU),
        };
        let mean_d = Some(&[-1i64][..]);
        let y = tch::no_grad(|| {
            let q_next = if self.cfg.double_q {
                let a = self.descend(&self.online, &bt.x_next);
                self.chosen_q(&self.target, &bt.x_next, &a.prevs, &a.idx)
            } else {
                self.descend(&self.target, &bt.x_next).q
            };
            let q_next = match self.cfg.aggregation {
                Aggregation::Cqn => q_next,
                Aggregation::Mean => q_next.mean_dim(mean_d, false, Kind::Float),
            };
            // Broadcast R and gamma^m (1 - done) over levels (and dimensions).
            let keep: Tensor = (1.0 - &bt.done) * &disc;
            let (r, keep) = match self.cfg.aggregation {
                Aggregation::Cqn => (bt.reward.reshape(&[1, -1, 1]), keep.reshape(&[1, -1, 1])),
                Aggregation::Mean => (bt.reward.reshape(&[1, -1]), keep.reshape(&[1, -1])),
            };
            r + keep * q_next
        });
        let (idx, prevs) = self.encode_actions(&batch.action, bt.size);
        let q = self.chosen_q(&self.online, &bt.x, &prevs, &idx);
        let q = match self.cfg.aggregation {
            Aggregation::Cqn => q,
            Aggregation::Mean => q.mean_dim(mean_d, false, Kind::Float),
        };
        let err = &q - &y;
        let elementwise = match self.cfg.loss {
            Loss::Mse => err.square(),
            Loss::Huber => {
                let a = err.abs();
                let small = a.clamp_max(self.cfg.huber_delta);
                &small * &small * 0.5 + (a - &small) * self.cfg.huber_delta
            }
        };
        // Per transition: the mean over levels (and dimensions).
        let per_row = |t: &Tensor| match self.cfg.aggregation {
            Aggregation::Cqn => t.mean_dim(Some(&[0i64, 2][..]), false, Kind::Float),
            Aggregation::Mean => t.mean_dim(Some(&[0i64][..]), false, Kind::Float),
        };
        let per_transition = per_row(&elementwise);
        let loss = match &bt.weights {
            Some(w) => (per_transition * w).mean(Kind::Float),
            None => per_transition.mean(Kind::Float),
        };
        self.opt.zero_grad();
        loss.backward();
        self.opt.step();
        self.updates += 1;
        if self
            .updates
            .is_multiple_of(self.cfg.target_update_every as u64)
        {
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
                        let _ = t.lerp_(&s, tau);
                    }
                }
            });
        }
        Ok(LearnerUpdate {
            loss: loss.double_value(&[]),
            td_errors: to_vec(&per_row(&err.detach().abs())),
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

/// The mapping with every key the run leaves out taken from its `preset` (default `cqn`).
fn with_preset(value: &serde_yaml::Value) -> Result<serde_yaml::Value, HyperError> {
    let mut map = match value {
        serde_yaml::Value::Null => serde_yaml::Mapping::new(),
        serde_yaml::Value::Mapping(m) => m.clone(),
        _ => return Err(HyperError::new("hyperparameters", "must be a mapping")),
    };
    let preset = match map.get("preset") {
        None => Preset::Cqn,
        Some(v) => serde_yaml::from_value(v.clone()).map_err(|_| {
            HyperError::new(
                "hyperparameters.preset",
                format!("unknown preset {v:?} (valid presets: cqn, decqn)"),
            )
        })?,
    };
    let defaults = serde_yaml::to_value(CqnConfig::preset(preset)).expect("config serialises");
    if let serde_yaml::Value::Mapping(d) = defaults {
        for (k, v) in d {
            map.entry(k).or_insert(v);
        }
    }
    Ok(serde_yaml::Value::Mapping(map))
}

pub fn resolve(value: &serde_yaml::Value, run: RunLength) -> Result<serde_yaml::Value, HyperError> {
    resolve_off_policy::<CqnConfig>(&with_preset(value)?, run, DEFAULT_CAPACITY)
}

pub fn build(value: &serde_yaml::Value, ctx: &BuildContext) -> Result<Box<dyn Agent>, HyperError> {
    let (cfg, sections) =
        parse_off_policy::<CqnConfig>(&with_preset(value)?, ctx.run_length(), DEFAULT_CAPACITY)?;
    let schedule = UpdateSchedule {
        batch_size: cfg.batch_size,
        learning_starts: cfg.learning_starts,
        updates_per_episode: 0,
        train_freq: cfg.train_freq,
        gradient_steps: cfg.gradient_steps,
    };
    let (n_step, gamma) = (cfg.n_step, cfg.gamma);
    let learner = Cqn::new(cfg, ctx.dims.obs, ctx.dims.goal, ctx.dims.action, ctx.seed)
        .map_err(|e| e.within("hyperparameters"))?;
    Ok(Box::new(
        OffPolicyAgent::new("cqn", learner, &sections, schedule, ctx)?.with_n_step(n_step, gamma),
    ))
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
