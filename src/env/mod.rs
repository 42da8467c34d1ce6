//! Goal-conditioned environments: a MuJoCo scene plus a [`Task`] that randomises it, observes it
//! and says what success is. The env knows nothing about learning.
//!
//! An episode: [`Env::reset`] from a seed gives a [`GoalObs`]; [`Env::step`] takes an action in
//! [-1, 1]^A (non-finite values are an error, out-of-range values are clipped), runs the task's
//! physics substeps and returns the next observation with the sparse reward
//! `compute_reward(achieved_goal, desired_goal)` (1 on success, else 0; or 0 and -1 with
//! [`Reward::MinusOneZero`]), `success`, `terminated` (on success, unless
//! `success_ends_episode` is off) and `truncated` (at the step limit, when not terminated).

pub mod control;
pub mod goal;
pub mod mjcf;
pub mod oracle;
pub mod panda;
pub mod scene;
pub mod tasks;

pub use goal::{GoalSpace, Reward};

use crate::mujoco::{Data, MjError, Model, State};
use crate::rng::Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// One observation of a goal-conditioned env.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalObs {
    pub observation: Vec<f32>,
    pub achieved_goal: Vec<f32>,
    pub desired_goal: Vec<f32>,
}

/// The result of one [`Env::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub obs: GoalObs,
    pub reward: f32,
    pub success: bool,
    pub terminated: bool,
    pub truncated: bool,
}

/// What `runner tasks` lists, and what a learner needs to size its networks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskInfo {
    pub name: &'static str,
    pub summary: &'static str,
    pub obs_dim: usize,
    pub goal_dim: usize,
    pub action_dim: usize,
    /// Observation layout: (field, size) in order.
    pub observation_layout: Vec<(&'static str, usize)>,
    /// What phi(s) is, what g is, and the success rule.
    pub success_rule: String,
    /// What a reset randomises (ranges), and any deterministic pre-grasp.
    pub randomisation: String,
    pub eps: f64,
    /// Physics substeps per action and the physics timestep.
    pub substeps: usize,
    pub timestep: f64,
    /// Debug tasks are for tests and examples, not for studies.
    pub debug: bool,
    /// The scene file, relative to the MJCF directory.
    pub scene: &'static str,
    /// The paper's state size for the task (observation and goal together), with what ours has
    /// and what differs; `None` for debug tasks.
    pub paper_state: Option<(usize, &'static str)>,
    /// RLBench's success condition, and how ours differs from it (`None`: it is exactly ours).
    pub rlbench_success: (&'static str, Option<&'static str>),
}

/// Env settings that belong to a run spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub task: String,
    /// Episode step limit (truncation).
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    /// Success threshold in goal space; `None` means the task's default.
    #[serde(default)]
    pub eps: Option<f64>,
    /// How `a[7]` commands the gripper (tasks that lock the gripper ignore it).
    #[serde(default)]
    pub gripper: Gripper,
    /// Appends a copy of the desired goal to the observation, as Reach Target's observation
    /// held its target before commit 3cb6611 (a HER-relabelled goal then contradicts the
    /// copy). Off by default; for studying what that input did to learning.
    #[serde(default)]
    pub goal_in_observation: bool,
    /// The sparse reward's values: `zero_one` (1 on success, else 0; the default) or
    /// `minus_one_zero` (0 on success, else -1, as gymnasium-robotics' Fetch tasks).
    #[serde(default, skip_serializing_if = "Reward::is_default")]
    pub reward: Reward,
    /// Whether success ends the episode (`terminated`; the default). Off, episodes run to
    /// `max_steps` and end truncated, as gymnasium-robotics' Fetch tasks.
    #[serde(default = "default_true", skip_serializing_if = "is_true")]
    pub success_ends_episode: bool,
    /// Appends a copy of the achieved goal to the observation (after the desired goal's copy,
    /// if any), as stable-baselines3's goal-env policies see it (they concatenate all three
    /// parts of the dict observation). Off by default.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub achieved_goal_in_observation: bool,
}

fn default_true() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

/// How the gripper action `a[7]` in [-1, 1] becomes a finger target. Both read it as RLBench's
/// gripper value `(a[7] + 1) / 2` in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Gripper {
    /// The opening of each finger is `(a[7] + 1) / 2 * 0.04` m (the default, and what runs
    /// made before this setting existed used).
    #[default]
    Continuous,
    /// RLBench's discrete gripper action (the paper's stack): at or above 0.5 (`a[7] >= 0`) the
    /// gripper opens fully, below it closes.
    Discrete,
}

/// Steps per episode when a config does not say.
pub fn default_max_steps() -> usize {
    200
}

impl EnvConfig {
    pub fn new(task: &str) -> Self {
        EnvConfig {
            task: task.to_string(),
            max_steps: default_max_steps(),
            eps: None,
            gripper: Gripper::default(),
            goal_in_observation: false,
            reward: Reward::default(),
            success_ends_episode: true,
            achieved_goal_in_observation: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("unknown task '{name}' (valid tasks: {valid})")]
    UnknownTask { name: String, valid: String },
    #[error("action has {got} values, task {task} expects {expected}")]
    ActionLength {
        task: String,
        got: usize,
        expected: usize,
    },
    #[error("action[{index}] is {value}: actions must be finite")]
    NonFiniteAction { index: usize, value: f32 },
    #[error("step called before reset")]
    NotReset,
    #[error("{0}")]
    Invalid(String),
    /// A reset could not place the scene (pre-grasp IK did not converge, the object is not
    /// held): [`Env::reset`] retries with a derived seed.
    #[error("{0}")]
    Placement(String),
    #[error(
        "{task}: reset with seed {seed} failed {attempts} times (the seed, then {retries} \
         derived retry seeds); last: {last}",
        retries = attempts - 1
    )]
    ResetFailed {
        task: String,
        seed: u64,
        attempts: u32,
        last: String,
    },
    #[error(transparent)]
    MuJoCo(#[from] MjError),
}

/// A task: owns its scene model and everything task-specific. Physics lives in `Data`.
pub trait Task: Send {
    fn info(&self) -> TaskInfo;
    fn model(&self) -> &Model;
    fn goal_space(&self) -> GoalSpace;
    /// Puts `data` into a randomised initial state drawn from `rng` (the task's own generator,
    /// seeded from the reset seed), including any pre-grasp. Leaves `data` forward-computed.
    /// A placement that fails (IK, grasp) returns [`EnvError::Placement`], and the env retries.
    fn reset(&mut self, data: &mut Data, rng: &mut Rng) -> Result<(), EnvError>;
    /// Writes controls for a clipped action in [-1, 1]^A.
    fn apply_action(&mut self, data: &mut Data, action: &[f64]) -> Result<(), EnvError>;
    /// Observation, achieved goal phi(s) and desired goal g of the current state. The
    /// observation holds no copy of g (as in gymnasium-robotics' goal envs): g reaches the
    /// learner once, through `desired_goal`, so a HER-relabelled goal never contradicts it.
    fn observe(&self, data: &Data) -> GoalObs;
    /// Makes `goal` the desired goal of the current state until the next reset, changing nothing
    /// the observation depends on: moves the goal's marker (target, sphere, button) to the
    /// goal's position and keeps the remaining dims (flags, set points) as the task's goal.
    /// With it a test builds "this state, with that goal", the input HER claims to produce.
    fn set_goal(&mut self, data: &mut Data, goal: &[f32]) -> Result<(), EnvError>;
    /// The task's own success detector, computed from the physical state (RLBench's condition,
    /// e.g. "button travel > 3 mm"), independent of the goal space. Tasks choose phi, g and eps
    /// so that it agrees with the goal-space reward; the default is the goal-space test.
    fn detect_success(&self, data: &Data) -> bool {
        let o = self.observe(data);
        self.goal_space()
            .is_success(&o.achieved_goal, &o.desired_goal)
    }
}

/// The MJCF directory: `$PANDA_RL_MJCF_DIR`, else the crate's `mjcf/`.
pub fn mjcf_dir() -> PathBuf {
    std::env::var_os("PANDA_RL_MJCF_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf")))
}

/// A goal-conditioned environment.
pub struct Env {
    task: Box<dyn Task>,
    data: Data,
    goal: GoalSpace,
    info: TaskInfo,
    max_steps: usize,
    steps: usize,
    seed: Option<u64>,
    rng: Rng,
    action: Vec<f64>,
    last_retries: u32,
    total_retries: u64,
    goal_in_observation: bool,
    success_ends_episode: bool,
    achieved_goal_in_observation: bool,
}

/// Attempts of one [`Env::reset`]: the seed itself, then derived seeds (RLBench retries a
/// failed placement too). 16 attempts make a failure practically impossible unless a
/// task's placement is broken (10,000 consecutive seeds per task needed at most 2; see the
/// README).
pub const RESET_ATTEMPTS: u32 = 16;

/// The task generator's seed of attempt `attempt` of a reset with `seed`: the seed itself first,
/// then seeds derived from it alone (same seed, same retries, same bytes).
pub fn reset_attempt_seed(seed: u64, attempt: u32) -> u64 {
    if attempt == 0 {
        seed
    } else {
        crate::rng::derive_seed(seed, "reset_retry", u64::from(attempt))
    }
}

impl Env {
    pub fn new(cfg: &EnvConfig) -> Result<Env, EnvError> {
        let task = tasks::make(&cfg.task, cfg)?;
        Env::from_task(task, cfg)
    }

    pub fn from_task(task: Box<dyn Task>, cfg: &EnvConfig) -> Result<Env, EnvError> {
        if cfg.max_steps == 0 {
            return Err(EnvError::Invalid("max_steps must be at least 1".into()));
        }
        let data = Data::new(task.model());
        let mut goal = task.goal_space();
        if let Some(eps) = cfg.eps {
            if !(eps.is_finite() && eps > 0.0) {
                return Err(EnvError::Invalid(format!("eps must be > 0, got {eps}")));
            }
            goal.eps = eps;
        }
        goal.reward = cfg.reward;
        let mut info = task.info();
        info.eps = goal.eps;
        if cfg.goal_in_observation {
            info.obs_dim += info.goal_dim;
            info.observation_layout.push(("goal_copy", info.goal_dim));
        }
        if cfg.achieved_goal_in_observation {
            info.obs_dim += info.goal_dim;
            info.observation_layout
                .push(("achieved_goal_copy", info.goal_dim));
        }
        Ok(Env {
            goal_in_observation: cfg.goal_in_observation,
            success_ends_episode: cfg.success_ends_episode,
            achieved_goal_in_observation: cfg.achieved_goal_in_observation,
            action: vec![0.0; info.action_dim],
            task,
            data,
            goal,
            info,
            max_steps: cfg.max_steps,
            steps: 0,
            seed: None,
            rng: Rng::seed_from_u64(0),
            last_retries: 0,
            total_retries: 0,
        })
    }

    pub fn info(&self) -> &TaskInfo {
        &self.info
    }
    pub fn goal_space(&self) -> GoalSpace {
        self.goal
    }
    pub fn obs_dim(&self) -> usize {
        self.info.obs_dim
    }
    pub fn goal_dim(&self) -> usize {
        self.info.goal_dim
    }
    pub fn action_dim(&self) -> usize {
        self.info.action_dim
    }
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }
    /// Steps taken in the current episode.
    pub fn steps(&self) -> usize {
        self.steps
    }
    pub fn data(&self) -> &Data {
        &self.data
    }
    pub fn model(&self) -> &Model {
        self.task.model()
    }

    /// Exactly the function the env uses for its own reward.
    pub fn compute_reward(&self, achieved_goal: &[f32], desired_goal: &[f32]) -> f32 {
        self.goal.compute_reward(achieved_goal, desired_goal)
    }

    /// Starts an episode; the task's generator is seeded from `seed` alone. A failed placement
    /// is retried with [`reset_attempt_seed`]s, at most [`RESET_ATTEMPTS`] attempts in all,
    /// then [`EnvError::ResetFailed`] names the task and the seed.
    pub fn reset(&mut self, seed: u64) -> Result<GoalObs, EnvError> {
        self.seed = None;
        let mut last = String::new();
        for attempt in 0..RESET_ATTEMPTS {
            self.rng = Rng::seed_from_u64(reset_attempt_seed(seed, attempt));
            self.data.reset();
            match self.task.reset(&mut self.data, &mut self.rng) {
                Ok(()) => {
                    self.steps = 0;
                    self.seed = Some(seed);
                    self.last_retries = attempt;
                    self.total_retries += u64::from(attempt);
                    return Ok(self.observe());
                }
                Err(EnvError::Placement(why)) => last = why,
                Err(e) => return Err(e),
            }
        }
        Err(EnvError::ResetFailed {
            task: self.info.name.to_string(),
            seed,
            attempts: RESET_ATTEMPTS,
            last,
        })
    }

    /// Retries the last successful reset needed (0: the seed itself placed the scene).
    pub fn last_reset_retries(&self) -> u32 {
        self.last_retries
    }

    /// Retries of every reset of this env so far.
    pub fn total_reset_retries(&self) -> u64 {
        self.total_retries
    }

    /// The full simulator state (for saved episodes).
    pub fn sim_state(&self) -> State {
        self.data.state()
    }

    /// Overwrites the simulator state after a reset with the same seed (for replay).
    pub fn restore_sim_state(&mut self, state: &State) -> Result<GoalObs, EnvError> {
        if self.seed.is_none() {
            return Err(EnvError::NotReset);
        }
        self.data.set_state(state)?;
        Ok(self.observe())
    }

    /// Digest of the full simulator state.
    pub fn state_digest(&self) -> u64 {
        self.data.state_digest()
    }

    /// The task's own success detector on the current state (see [`Task::detect_success`]).
    pub fn detect_success(&self) -> bool {
        self.task.detect_success(&self.data)
    }

    pub fn observe(&self) -> GoalObs {
        let mut obs = self.task.observe(&self.data);
        if self.goal_in_observation {
            obs.observation.extend_from_slice(&obs.desired_goal);
        }
        if self.achieved_goal_in_observation {
            obs.observation.extend_from_slice(&obs.achieved_goal);
        }
        obs
    }

    /// The current state with `goal` as its desired goal (see [`Task::set_goal`]).
    pub fn set_goal(&mut self, goal: &[f32]) -> Result<GoalObs, EnvError> {
        if self.seed.is_none() {
            return Err(EnvError::NotReset);
        }
        if goal.len() != self.info.goal_dim || goal.iter().any(|g| !g.is_finite()) {
            return Err(EnvError::Invalid(format!(
                "{}: a goal needs {} finite values, got {goal:?}",
                self.info.name, self.info.goal_dim
            )));
        }
        self.task.set_goal(&mut self.data, goal)?;
        self.data.forward()?;
        Ok(self.observe())
    }

    pub fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        if self.seed.is_none() {
            return Err(EnvError::NotReset);
        }
        if action.len() != self.info.action_dim {
            return Err(EnvError::ActionLength {
                task: self.info.name.to_string(),
                got: action.len(),
                expected: self.info.action_dim,
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
            return Err(EnvError::NonFiniteAction { index, value });
        }
        for (dst, &a) in self.action.iter_mut().zip(action) {
            *dst = f64::from(a.clamp(-1.0, 1.0));
        }
        self.task.apply_action(&mut self.data, &self.action)?;
        for _ in 0..self.info.substeps {
            self.data.step()?;
        }
        // mj_step leaves body and site poses one substep behind qpos: bring them up to date.
        self.data.kinematics()?;
        self.steps += 1;
        let obs = self.observe();
        let success = self.goal.is_success(&obs.achieved_goal, &obs.desired_goal);
        let terminated = success && self.success_ends_episode;
        Ok(Step {
            obs,
            reward: self.goal.reward.value(success),
            success,
            terminated,
            truncated: !terminated && self.steps >= self.max_steps,
        })
    }
}
