//! The run spec: everything one training run needs, complete and saved beside its results.

use crate::env::{default_max_steps, EnvConfig};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Greedy evaluation schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSpec {
    /// Evaluate after every `every` training episodes.
    #[serde(default = "default_eval_every")]
    pub every: u64,
    /// Greedy episodes per evaluation.
    #[serde(default = "default_eval_episodes")]
    pub episodes: u64,
}

fn default_eval_every() -> u64 {
    10
}
fn default_eval_episodes() -> u64 {
    10
}

impl Default for EvalSpec {
    fn default() -> Self {
        EvalSpec {
            every: default_eval_every(),
            episodes: default_eval_episodes(),
        }
    }
}

/// Which episodes are saved for `runner replay`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaveEpisodesSpec {
    /// Save every Mth training episode (0: none).
    #[serde(default = "default_train_every")]
    pub train_every: u64,
    /// Save every evaluation episode.
    #[serde(default = "default_true")]
    pub eval: bool,
}

fn default_train_every() -> u64 {
    100
}
fn default_true() -> bool {
    true
}
fn is_true(b: &bool) -> bool {
    *b
}

impl Default for SaveEpisodesSpec {
    fn default() -> Self {
        SaveEpisodesSpec {
            train_every: default_train_every(),
            eval: true,
        }
    }
}

/// Watching a run while it trains: TensorBoard event files and the collapse warning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonitorSpec {
    /// Write TensorBoard event files to `<run>/tb/`.
    #[serde(default = "default_true")]
    pub tensorboard: bool,
    /// Warn when a 50-episode block of the training loss is more than this factor above the
    /// lowest block while the smoothed evaluation success is high.
    #[serde(default = "default_collapse_factor")]
    pub collapse_factor: f64,
}

fn default_collapse_factor() -> f64 {
    2.0
}

impl Default for MonitorSpec {
    fn default() -> Self {
        MonitorSpec {
            tensorboard: true,
            collapse_factor: default_collapse_factor(),
        }
    }
}

impl MonitorSpec {
    pub fn is_default(&self) -> bool {
        *self == MonitorSpec::default()
    }
}

pub(crate) fn default_checkpoint_every() -> u64 {
    50
}
fn default_hyperparameters() -> serde_yaml::Value {
    serde_yaml::Value::Mapping(Default::default())
}

/// One run. `hyperparameters` belong to `algorithm` and are resolved (every default written
/// out) by [`crate::agent::registry::resolve_hyperparameters`] before the spec is saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub task: String,
    /// Name of the algorithm variant (for folders and reports); defaults to the algorithm.
    #[serde(default)]
    pub variant: String,
    pub algorithm: String,
    /// Whose learner trains: ours, or stable-baselines3's (`sb3`; written only then).
    #[serde(default, skip_serializing_if = "Implementation::is_ours")]
    pub implementation: Implementation,
    pub seed: u64,
    /// Training episodes.
    pub episodes: u64,
    /// Episode step limit.
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    /// Success threshold in goal space (`null`: the task's default).
    #[serde(default)]
    pub eps: Option<f64>,
    /// How `a[7]` commands the gripper: continuous (the default) or discrete (RLBench's).
    #[serde(default)]
    pub gripper: crate::env::Gripper,
    /// The env appends a copy of the desired goal to the observation (default off; written
    /// into run.yaml only when on, so older runs' specs read and write unchanged).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub goal_in_observation: bool,
    /// The sparse reward's values (`zero_one`, the default, or `minus_one_zero`; written only
    /// when not the default).
    #[serde(default, skip_serializing_if = "crate::env::Reward::is_default")]
    pub reward: crate::env::Reward,
    /// Whether success ends the episode (default true; written only when false).
    #[serde(default = "default_true", skip_serializing_if = "is_true")]
    pub success_ends_episode: bool,
    /// The env appends a copy of the achieved goal to the observation (default off; written
    /// only when on).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub achieved_goal_in_observation: bool,
    #[serde(default)]
    pub eval: EvalSpec,
    /// Checkpoint after every C training episodes (and at the end, and on a stop signal).
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: u64,
    #[serde(default)]
    pub save_episodes: SaveEpisodesSpec,
    /// Written into run.yaml only when not the default, so older runs' specs are unchanged.
    #[serde(default, skip_serializing_if = "MonitorSpec::is_default")]
    pub monitor: MonitorSpec,
    #[serde(default = "default_hyperparameters")]
    pub hyperparameters: serde_yaml::Value,
}

/// Whose learner trains a run: ours (`panda_rl`) or stable-baselines3's (`sb3`, through the
/// `panda_rl` Python package: see `experiment::sb3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Implementation {
    #[default]
    PandaRl,
    Sb3,
}

impl Implementation {
    pub fn is_ours(&self) -> bool {
        *self == Implementation::PandaRl
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// A bad value: the key it is under (none for YAML that does not parse) and what is wrong.
    #[error("{path}: {}{message}", .key.as_ref().map_or(String::new(), |k| format!("{k}: ")))]
    Invalid {
        path: String,
        key: Option<String>,
        message: String,
    },
}

impl RunSpec {
    pub fn env_config(&self) -> EnvConfig {
        EnvConfig {
            task: self.task.clone(),
            max_steps: self.max_steps,
            eps: self.eps,
            gripper: self.gripper,
            goal_in_observation: self.goal_in_observation,
            reward: self.reward,
            success_ends_episode: self.success_ends_episode,
            achieved_goal_in_observation: self.achieved_goal_in_observation,
        }
    }

    pub fn from_yaml(text: &str, path: &str) -> Result<RunSpec, SpecError> {
        let spec: RunSpec = serde_yaml::from_str(text).map_err(|e| SpecError::Invalid {
            path: path.to_string(),
            key: None,
            message: e.to_string(),
        })?;
        spec.resolve(path)
    }

    pub fn load(path: &Path) -> Result<RunSpec, SpecError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Io {
            path: shown.clone(),
            source,
        })?;
        RunSpec::from_yaml(&text, &shown)
    }

    pub fn to_yaml(&self) -> String {
        serde_yaml::to_string(self).expect("run spec serialises")
    }

    /// Checks every value and writes out every default; `path` names the source in errors.
    pub fn resolve(self, path: &str) -> Result<RunSpec, SpecError> {
        self.resolve_with(path, Scenes::Load)
    }

    /// [`RunSpec::resolve`], where `Scenes::Skip` leaves out building the task's env (which
    /// reads its MJCF files): for commands that only read finished run folders.
    pub fn resolve_with(mut self, path: &str, scenes: Scenes) -> Result<RunSpec, SpecError> {
        let invalid = |key: &str, message: String| SpecError::Invalid {
            path: path.to_string(),
            key: Some(key.to_string()),
            message,
        };
        if !crate::env::tasks::NAMES.contains(&self.task.as_str()) {
            return Err(invalid(
                "task",
                format!(
                    "unknown task '{}' (valid tasks: {})",
                    self.task,
                    crate::env::tasks::NAMES.join(", ")
                ),
            ));
        }
        if self.variant.is_empty() {
            self.variant = self.algorithm.clone();
        }
        if !is_safe_name(&self.variant) {
            return Err(invalid(
                "variant",
                format!(
                    "'{}' must be letters, digits, '_', '-' or '.' (it names a folder)",
                    self.variant
                ),
            ));
        }
        if self.episodes == 0 {
            return Err(invalid("episodes", "must be at least 1".into()));
        }
        if self.max_steps == 0 {
            return Err(invalid("max_steps", "must be at least 1".into()));
        }
        if let Some(eps) = self.eps {
            if !(eps.is_finite() && eps > 0.0) {
                return Err(invalid(
                    "eps",
                    format!("must be a positive number, got {eps}"),
                ));
            }
        }
        if self.eval.every == 0 {
            return Err(invalid("eval.every", "must be at least 1".into()));
        }
        if self.eval.episodes == 0 {
            return Err(invalid("eval.episodes", "must be at least 1".into()));
        }
        if self.checkpoint_every == 0 {
            return Err(invalid("checkpoint_every", "must be at least 1".into()));
        }
        let f = self.monitor.collapse_factor;
        if !(f.is_finite() && f > 1.0) {
            return Err(invalid(
                "monitor.collapse_factor",
                format!("must be a number above 1, got {f}"),
            ));
        }
        if self.implementation == Implementation::Sb3 {
            for (key, on) in [
                ("goal_in_observation", self.goal_in_observation),
                (
                    "achieved_goal_in_observation",
                    self.achieved_goal_in_observation,
                ),
            ] {
                if on {
                    return Err(invalid(
                        key,
                        "is not available to implementation: sb3 (SB3's policies read the dict \
                         observation, which holds observation, achieved and desired goal)"
                            .into(),
                    ));
                }
            }
        }
        // The task checks its own settings (eps ranges, its scene files) before any work.
        if scenes == Scenes::Load {
            crate::env::Env::new(&self.env_config()).map_err(|e| match e {
                crate::env::EnvError::Invalid(m) if m.contains("eps") => invalid("eps", m),
                e => invalid("task", format!("{} cannot be built: {e}", self.task)),
            })?;
        }
        let run = crate::agent::RunLength {
            episodes: self.episodes,
            max_steps: self.max_steps,
        };
        self.hyperparameters = match self.implementation {
            Implementation::PandaRl => crate::agent::registry::resolve_hyperparameters(
                &self.algorithm,
                &self.hyperparameters,
                run,
            ),
            Implementation::Sb3 => {
                super::sb3_keys::resolve(&self.algorithm, &self.hyperparameters, run)
            }
        }
        .map_err(|e| invalid(&e.key, e.message))?;
        Ok(self)
    }
}

/// Whether resolving a run spec builds the task's env, which loads its MJCF files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scenes {
    Load,
    Skip,
}

/// Names that are safe as a single path component.
pub fn is_safe_name(s: &str) -> bool {
    !s.is_empty()
        && s != "."
        && s != ".."
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_written_out_and_errors_name_the_key() {
        let s = RunSpec::from_yaml(
            "task: point_reach\nalgorithm: random\nseed: 3\nepisodes: 5\n",
            "x.yaml",
        )
        .unwrap();
        assert_eq!(s.variant, "random");
        assert_eq!(s.max_steps, 200);
        assert_eq!(s.eval, EvalSpec::default());
        let again = RunSpec::from_yaml(&s.to_yaml(), "y.yaml").unwrap();
        assert_eq!(again, s);

        let e = RunSpec::from_yaml(
            "task: nope\nalgorithm: random\nseed: 3\nepisodes: 5\n",
            "x.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("x.yaml: task: unknown task 'nope' (valid tasks: "),
            "{e}"
        );
        let e = RunSpec::from_yaml(
            "task: point_reach\nalgorithm: random\nseed: 3\nepisodes: 5\nbogus: 1\n",
            "x.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("unknown field `bogus`"), "{e}");
        let e = RunSpec::from_yaml(
            "task: point_reach\nalgorithm: random\nseed: 3\nepisodes: 0\n",
            "x.yaml",
        )
        .unwrap_err()
        .to_string();
        assert_eq!(e, "x.yaml: episodes: must be at least 1");
    }
}
