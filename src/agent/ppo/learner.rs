//! The PPO agent: policy and value networks, the rollout, the normaliser, the optimizer and its
//! update.

use super::config::PpoConfig;
use super::rollout::{gae, Rollout};
use crate::agent::batch::row;
use crate::agent::hyperparameters::{bad, check_at_least, HyperError, Hyperparameters};
use crate::agent::nn::gaussian::{diag_gaussian_entropy, diag_gaussian_log_prob, normal_vec};
use crate::agent::nn::nets::{named_values, to_vec, Init, Mlp};
use crate::agent::nn::normalizer::Normalizer;
use crate::agent::nn::optim::{clip_grad_norm, Adam, ParamGroup};
use crate::agent::saved::{copy_saved, read_networks, read_state, Arch};
use crate::agent::{Agent, Diagnostics, Dims, Transition, UpdateStats};
use crate::env::GoalObs;
use crate::rng::{stream, Rng};
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use anyhow::{bail, Result};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// What `act(explore = true)` remembers for the following `observe`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Pending {
    input: Vec<f32>,
    action: Vec<f32>,
    log_prob: f32,
    value: f32,
}

#[derive(Debug, Serialize, Deserialize)]
struct SavedState {
    config: PpoConfig,
    dims: (usize, usize, usize),
    env_steps: u64,
    rollouts: u64,
    gradient_steps: u64,
    sample_rng: Rng,
    shuffle_rng: Rng,
    pending: Option<Pending>,
    #[serde(default)]
    counted: Option<Vec<f32>>,
}

/// The PPO agent.
pub struct Ppo {
    cfg: PpoConfig,
    dims: Dims,
    pi: Mlp,
    vf: Mlp,
    log_std: Tensor,
    optimizer: Adam,
    norm: Option<Normalizer>,
    sample_rng: Rng,
    shuffle_rng: Rng,
    rollout: Rollout,
    pending: Option<Pending>,
    /// V of the last non-terminal next observation, reused when the next act sees the same
    /// input (the same network and normaliser give the same bits).
    next_value_cache: Option<(Vec<f32>, f32)>,
    /// KL and clip fraction of the minibatches since last taken (not checkpointed).
    diagnostics: Diagnostics,
    /// The raw input (observation ++ goal) of a continuing episode's next observation, already
    /// added to the normaliser by `observe`, so that the following `act` does not add it again.
    counted: Option<Vec<f32>>,
    env_steps: u64,
    rollouts: u64,
    gradient_steps: u64,
}

impl Ppo {
    /// Networks from the run seed (stream `ppo/init`: 0 policy, 1 value).
    pub fn new(cfg: PpoConfig, dims: Dims, seed: u64) -> Result<Self, HyperError> {
        cfg.validate()?;
        if dims.obs + dims.goal < 1 {
            return Err(bad(
                "obs_dim",
                "observation plus goal must not be empty".into(),
            ));
        }
        check_at_least("action_dim", dims.action, 1)?;
        let input = dims.obs + dims.goal;
        let net = |hidden: &[usize], out: usize, out_gain: f64, index: u64| {
            let mut sizes = vec![input];
            sizes.extend(hidden);
            sizes.push(out);
            let last = sizes.len() - 2;
            let ortho = cfg.ortho_init;
            Mlp::with_activation(
                &sizes,
                cfg.activation,
                |l| match (ortho, l == last) {
                    (false, _) => Init::TorchDefault,
                    (true, false) => Init::Orthogonal {
                        gain: std::f64::consts::SQRT_2,
                    },
                    (true, true) => Init::Orthogonal { gain: out_gain },
                },
                &mut stream(seed, "ppo/init", index),
            )
        };
        let pi = net(&cfg.pi_net, dims.action, 0.01, 0);
        let vf = net(&cfg.vf_net, 1, 1.0, 1);
        let log_std =
            Tensor::of_slice(&vec![cfg.log_std_init as f32; dims.action]).set_requires_grad(true);
        let mut params = pi.parameters();
        params.extend(vf.parameters());
        params.push(log_std.shallow_clone());
        let optimizer = Adam::new(
            vec![ParamGroup::new(params, cfg.lr)],
            0.9,
            0.999,
            cfg.adam_eps,
        );
        let norm = cfg
            .normalize
            .enabled
            .then(|| Normalizer::new(input, cfg.normalize.clip));
        Ok(Ppo {
            dims,
            pi,
            vf,
            log_std,
            optimizer,
            norm,
            sample_rng: stream(seed, "ppo/sample", 0),
            shuffle_rng: stream(seed, "ppo/shuffle", 0),
            rollout: Rollout::default(),
            pending: None,
            next_value_cache: None,
            diagnostics: Diagnostics::default(),
            counted: None,
            env_steps: 0,
            rollouts: 0,
            gradient_steps: 0,
            cfg,
        })
    }

    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    pub fn input_dim(&self) -> usize {
        self.dims.obs + self.dims.goal
    }

    /// The rollout collected so far.
    pub fn rollout(&self) -> &Rollout {
        &self.rollout
    }

    /// Training transitions observed.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Completed rollout updates.
    pub fn rollouts(&self) -> u64 {
        self.rollouts
    }

    pub fn gradient_steps(&self) -> u64 {
        self.gradient_steps
    }

    /// Observation ++ desired goal, raw.
    fn raw_input(obs: &GoalObs) -> Vec<f32> {
        let mut x = Vec::with_capacity(obs.observation.len() + obs.desired_goal.len());
        x.extend_from_slice(&obs.observation);
        x.extend_from_slice(&obs.desired_goal);
        x
    }

    /// Observation ++ desired goal, normalised with the current statistics.
    pub fn input_of(&self, obs: &GoalObs) -> Vec<f32> {
        assert!(
            obs.observation.len() == self.dims.obs && obs.desired_goal.len() == self.dims.goal,
            "ppo: observation/goal sizes do not match the agent's"
        );
        let mut x = Vec::with_capacity(self.input_dim());
        x.extend_from_slice(&obs.observation);
        x.extend_from_slice(&obs.desired_goal);
        if let Some(n) = &self.norm {
            n.apply(&mut x);
        }
        x
    }

    /// V(s) for an observation, with the current statistics and network.
    pub fn value_of(&self, obs: &GoalObs) -> f32 {
        self.value_of_input(&self.input_of(obs))
    }

    fn value_of_input(&self, input: &[f32]) -> f32 {
        tch::no_grad(|| self.vf.forward(&row(input)).double_value(&[0, 0]) as f32)
    }

    /// The policy mean for an input (1 x A tensor).
    fn mean_of_input(&self, input: &[f32]) -> Tensor {
        tch::no_grad(|| self.pi.forward(&row(input)))
    }

    /// The policy's std, per action dimension.
    pub fn std(&self) -> Vec<f32> {
        to_vec(&self.log_std.exp())
    }

    /// Replaces the rollout being collected (benches and tests); dims are checked.
    pub fn set_rollout(&mut self, rollout: Rollout) -> Result<()> {
        rollout
            .check(self.input_dim(), self.dims.action)
            .map_err(anyhow::Error::msg)?;
        self.rollout = rollout;
        Ok(())
    }

    /// PPO epochs on the collected rollout, which is then cleared.
    pub fn train_rollout(&mut self) -> Result<UpdateStats> {
        let t = self.rollout.len();
        let mut stats = UpdateStats::default();
        if t == 0 {
            return Ok(stats);
        }
        let r = &self.rollout;
        let (adv, ret) = gae(
            &r.rewards,
            &r.values,
            &r.next_values,
            &r.episode_ends,
            self.cfg.gamma,
            self.cfg.gae_lambda,
        );
        let (d, a) = (self.input_dim() as i64, self.dims.action as i64);
        let x_all = Tensor::of_slice(&r.inputs).reshape(&[t as i64, d]);
        let a_all = Tensor::of_slice(&r.actions).reshape(&[t as i64, a]);
        let logp_all = Tensor::of_slice(&r.log_probs);
        let v_all = Tensor::of_slice(&r.values);
        let adv_all = Tensor::of_slice(&adv);
        let ret_all = Tensor::of_slice(&ret);
        let c = self.cfg.clip_range;
        let mut params = self.pi.parameters();
        params.extend(self.vf.parameters());
        params.push(self.log_std.shallow_clone());
        let mut order: Vec<i64> = (0..t as i64).collect();
        for _ in 0..self.cfg.n_epochs {
            shuffle(&mut self.shuffle_rng, &mut order);
            for chunk in order.chunks(self.cfg.batch_size) {
                let idx = Tensor::of_slice(chunk);
                let pick = |x: &Tensor| x.index_select(0, &idx);
                let x = pick(&x_all);
                let mean = self.pi.forward(&x);
                let log_prob = diag_gaussian_log_prob(&pick(&a_all), &mean, &self.log_std);
                let values = self.vf.forward(&x).reshape(&[-1]);
                let mut adv_b = pick(&adv_all);
                if self.cfg.normalize_advantage && chunk.len() > 1 {
                    let m = adv_b.mean(Kind::Float);
                    let s = adv_b.std(true);
                    adv_b = (adv_b - m) / (s + 1e-8);
                }
                let ratio = (log_prob - pick(&logp_all)).exp();
                tch::no_grad(|| {
                    // SB3's approx_kl and clip_fraction, read off the ratio.
                    let kl = (&ratio - 1.0 - ratio.log()).mean(Kind::Float);
                    let clipped = (&ratio - 1.0).abs().gt(c).to_kind(Kind::Float);
                    self.diagnostics.add("approx_kl", kl.double_value(&[]));
                    let fraction = clipped.mean(Kind::Float).double_value(&[]);
                    self.diagnostics.add("clip_fraction", fraction);
                });
                let surrogate =
                    (&adv_b * &ratio).min_other(&(&adv_b * ratio.clamp(1.0 - c, 1.0 + c)));
                let policy_loss = -surrogate.mean(Kind::Float);
                let values_pred = match self.cfg.clip_range_vf {
                    Some(cv) => {
                        let old = pick(&v_all);
                        &old + (&values - &old).clamp(-cv, cv)
                    }
                    None => values,
                };
                let value_loss = (pick(&ret_all) - values_pred).square().mean(Kind::Float);
                let entropy_loss = -diag_gaussian_entropy(&self.log_std);
                let loss =
                    policy_loss + entropy_loss * self.cfg.ent_coef + value_loss * self.cfg.vf_coef;
                self.optimizer.zero_grad();
                loss.backward();
                clip_grad_norm(&params, self.cfg.max_grad_norm);
                self.optimizer.step();
                stats.gradient_steps += 1;
                stats.loss_sum += loss.double_value(&[]);
                stats.loss_count += 1;
            }
        }
        self.gradient_steps += stats.gradient_steps;
        self.rollouts += 1;
        self.rollout.clear();
        self.next_value_cache = None;
        Ok(stats)
    }

    /// Layer multiply-adds of one minibatch step (backward = twice forward).
    pub fn minibatch_macs(&self) -> f64 {
        let b = self.cfg.batch_size;
        3.0 * (self.pi.forward_macs(b) + self.vf.forward_macs(b)) as f64
    }

    pub fn num_parameters(&self) -> usize {
        self.pi.numel() + self.vf.numel() + self.dims.action
    }

    fn named_parameters(&self) -> Vec<(String, Tensor)> {
        let mut p = self.pi.named_parameters("pi");
        p.extend(self.vf.named_parameters("vf"));
        p.push(("log_std".into(), self.log_std.shallow_clone()));
        p
    }

    /// Every parameter by name, as copies.
    pub fn parameter_values(&self) -> Vec<(String, Vec<f32>)> {
        named_values(self.named_parameters())
    }
}

/// Fisher-Yates shuffle from our generator.
fn shuffle(rng: &mut Rng, v: &mut [i64]) {
    for i in (1..v.len()).rev() {
        let j = rng.gen_range(0..=i);
        v.swap(i, j);
    }
}

const PREFIX: &str = "agent.ppo";

impl Agent for Ppo {
    fn act(&mut self, obs: &GoalObs, explore: bool) -> Vec<f32> {
        if explore {
            // VecNormalize's order: a new training observation joins the statistics before it
            // is normalised (unless `observe` already added it as the next observation).
            let raw = Self::raw_input(obs);
            if let Some(n) = &mut self.norm {
                if self.counted.take().as_ref() != Some(&raw) {
                    n.update(&raw);
                }
            }
        }
        let input = self.input_of(obs);
        let mean = self.mean_of_input(&input);
        if !explore {
            return to_vec(&mean.clamp(-1.0, 1.0));
        }
        let noise = Tensor::of_slice(&normal_vec(&mut self.sample_rng, self.dims.action))
            .reshape(&[1, self.dims.action as i64]);
        let (action, log_prob) = tch::no_grad(|| {
            let a = &mean + self.log_std.exp() * noise;
            let lp = diag_gaussian_log_prob(&a, &mean, &self.log_std);
            (a, lp.double_value(&[0]) as f32)
        });
        let value = match self.next_value_cache.take() {
            Some((cached, v)) if cached == input => v,
            _ => self.value_of_input(&input),
        };
        let action = to_vec(&action);
        let clipped = action.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
        self.pending = Some(Pending {
            input,
            action,
            log_prob,
            value,
        });
        clipped
    }

    fn observe(&mut self, t: &Transition) -> Result<UpdateStats> {
        let Some(p) = self.pending.take() else {
            bail!("ppo: observe() without a preceding act(explore = true)");
        };
        if t.action.len() != self.dims.action {
            bail!(
                "ppo: transition action has {} values, expected {}",
                t.action.len(),
                self.dims.action
            );
        }
        // The next observation of a continuing episode is the next one acted on: it joins the
        // statistics now (as VecNormalize adds each new observation before normalising it),
        // so V(s_{t+1}) here equals the V(s_{t+1}) the next step records. A truncated
        // episode's last observation is never acted on and is normalised without joining.
        self.counted = None;
        if !t.terminated && !t.truncated {
            if let Some(n) = &mut self.norm {
                let raw = Self::raw_input(t.next_obs);
                n.update(&raw);
                self.counted = Some(raw);
            }
        }
        let next_value = if t.terminated {
            self.next_value_cache = None;
            0.0
        } else {
            let next = self.input_of(t.next_obs);
            let v = self.value_of_input(&next);
            self.next_value_cache = Some((next, v));
            v
        };
        let r = &mut self.rollout;
        r.inputs.extend_from_slice(&p.input);
        r.actions.extend_from_slice(&p.action);
        r.log_probs.push(p.log_prob);
        r.values.push(p.value);
        r.rewards.push(t.reward);
        r.next_values.push(next_value);
        r.episode_ends.push(t.terminated || t.truncated);
        self.env_steps += 1;
        if self.rollout.len() >= self.cfg.n_steps {
            self.train_rollout()
        } else {
            Ok(UpdateStats::default())
        }
    }

    fn end_episode(&mut self, _episode: u64) -> Result<UpdateStats> {
        Ok(UpdateStats::default())
    }

    /// The mean std of the policy.
    fn take_diagnostics(&mut self) -> Vec<(&'static str, f64)> {
        self.diagnostics.take()
    }

    fn exploration(&self) -> f64 {
        let s = self.std();
        s.iter().map(|&x| f64::from(x)).sum::<f64>() / s.len() as f64
    }

    fn save(&self, ck: &mut Checkpoint) {
        ck.put_json(
            &format!("{PREFIX}/state"),
            &SavedState {
                config: self.cfg.clone(),
                dims: (self.dims.obs, self.dims.goal, self.dims.action),
                env_steps: self.env_steps,
                rollouts: self.rollouts,
                gradient_steps: self.gradient_steps,
                sample_rng: self.sample_rng.clone(),
                shuffle_rng: self.shuffle_rng.clone(),
                pending: self.pending.clone(),
                counted: self.counted.clone(),
            },
        );
        ck.put(&format!("{PREFIX}/rollout"), self.rollout.encode());
        ck.put_tensors(&format!("{PREFIX}/networks"), &self.named_parameters());
        self.optimizer.save(ck, &format!("{PREFIX}/optimizer"));
        if let Some(n) = &self.norm {
            n.save(ck, &format!("{PREFIX}/normalizer"));
        }
    }

    fn load(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        let arch = |d: (usize, usize, usize), c: &PpoConfig| {
            format!(
                "(obs, goal, action) {d:?}, pi_net {:?}, vf_net {:?}, normalize {}",
                c.pi_net, c.vf_net, c.normalize.enabled
            )
        };
        let ours = arch((self.dims.obs, self.dims.goal, self.dims.action), &self.cfg);
        let saved: SavedState = read_state(
            ck,
            &format!("{PREFIX}/state"),
            Arch {
                label: "",
                ours,
                of_saved: |s: &SavedState| arch(s.dims, &s.config),
            },
        )?;
        let rollout_name = format!("{PREFIX}/rollout");
        let rollout = Rollout::decode(ck.get(&rollout_name)?, self.input_dim(), self.dims.action)
            .map_err(|reason| CheckpointError::Section {
            section: rollout_name,
            reason,
        })?;
        let mut params = self.named_parameters();
        let tensors = read_networks(ck, &format!("{PREFIX}/networks"), &params)?;
        let mut norm = self.norm.clone();
        if let Some(n) = &mut norm {
            n.load(ck, &format!("{PREFIX}/normalizer"))?;
        }
        self.optimizer.load(ck, &format!("{PREFIX}/optimizer"))?;
        copy_saved(&mut params, &tensors);
        self.norm = norm;
        self.rollout = rollout;
        self.pending = saved.pending;
        self.counted = saved.counted;
        self.next_value_cache = None;
        self.env_steps = saved.env_steps;
        self.rollouts = saved.rollouts;
        self.gradient_steps = saved.gradient_steps;
        self.sample_rng = saved.sample_rng;
        self.shuffle_rng = saved.shuffle_rng;
        Ok(())
    }
}
