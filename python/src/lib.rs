//! `panda_rl._core`: the Rust side of the `panda_rl` Python package. A thin layer over
//! [`panda_rl::env::Env`]: every call catches panics and turns errors into Python exceptions
//! carrying the env's own messages. The gymnasium API itself lives in `panda_rl/env.py`.
//!
//! Arrays cross as little-endian `f32` bytes (numpy's `tobytes`/`frombuffer`), which keeps this
//! crate free of `unsafe` and of a numpy binding.

#![deny(unsafe_code)]

use panda_rl::env::scene::default_camera;
use panda_rl::env::{Env, EnvConfig, EnvError, Gripper, Reward};
use panda_rl::mujoco::render::Renderer;
use panda_rl::store::episodes::{read_episodes, EpisodeKind};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Runs `f`, turning a panic into a `RuntimeError` instead of letting it reach Python.
fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let what = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("unknown panic");
        Err(PyRuntimeError::new_err(format!(
            "panda_rl internal error (a bug, please report it): {what}"
        )))
    })
}

/// Bad input from the caller is a `ValueError`; anything else (MuJoCo, reset) a `RuntimeError`.
fn env_err(e: EnvError) -> PyErr {
    match e {
        EnvError::UnknownTask { .. }
        | EnvError::ActionLength { .. }
        | EnvError::NonFiniteAction { .. }
        | EnvError::Invalid(_) => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

fn f32s_from_bytes(bytes: &[u8], what: &str) -> PyResult<Vec<f32>> {
    if !bytes.len().is_multiple_of(4) {
        return Err(PyValueError::new_err(format!(
            "{what}: {} bytes is not a whole number of float32 values",
            bytes.len()
        )));
    }
    Ok(bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

fn f32_bytes<'py>(py: Python<'py>, values: &[f32]) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    PyBytes::new(py, &bytes)
}

/// One env. `unsendable`: the renderer's GL context belongs to the thread that made it, so
/// another thread touching the env gets a Python error instead of undefined behaviour.
#[pyclass(unsendable, module = "panda_rl._core")]
struct RawEnv {
    env: Env,
    renderer: Option<Renderer>,
}

#[pymethods]
impl RawEnv {
    #[new]
    #[pyo3(signature = (task, max_steps, eps, gripper, reward="zero_one", success_ends_episode=true))]
    fn new(
        task: &str,
        max_steps: usize,
        eps: Option<f64>,
        gripper: &str,
        reward: &str,
        success_ends_episode: bool,
    ) -> PyResult<RawEnv> {
        guarded(|| {
            let gripper = match gripper {
                "continuous" => Gripper::Continuous,
                "discrete" => Gripper::Discrete,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "unknown gripper '{other}' (valid: continuous, discrete)"
                    )))
                }
            };
            let reward = match reward {
                "zero_one" => Reward::ZeroOne,
                "minus_one_zero" => Reward::MinusOneZero,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "unknown reward '{other}' (valid: zero_one, minus_one_zero)"
                    )))
                }
            };
            let cfg = EnvConfig {
                task: task.to_string(),
                max_steps,
                eps,
                gripper,
                goal_in_observation: false,
                reward,
                success_ends_episode,
                achieved_goal_in_observation: false,
            };
            let env = Env::new(&cfg).map_err(env_err)?;
            Ok(RawEnv {
                env,
                renderer: None,
            })
        })
    }

    /// (name, obs_dim, goal_dim, action_dim, eps, seconds per step, summary)
    fn info(&self) -> (String, usize, usize, usize, f64, f64, String) {
        let i = self.env.info();
        (
            i.name.to_string(),
            i.obs_dim,
            i.goal_dim,
            i.action_dim,
            i.eps,
            i.substeps as f64 * i.timestep,
            i.summary.to_string(),
        )
    }

    /// Resets with the task seed `seed`; returns (observation, achieved_goal, desired_goal) as
    /// f32 bytes.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    )> {
        guarded(|| {
            let o = self.env.reset(seed).map_err(env_err)?;
            Ok((
                f32_bytes(py, &o.observation),
                f32_bytes(py, &o.achieved_goal),
                f32_bytes(py, &o.desired_goal),
            ))
        })
    }

    /// One step with an action given as f32 bytes; returns (observation, achieved_goal,
    /// desired_goal, reward, success, terminated, truncated).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &[u8],
    ) -> PyResult<(
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        f32,
        bool,
        bool,
        bool,
    )> {
        guarded(|| {
            let action = f32s_from_bytes(action, "action")?;
            let s = self.env.step(&action).map_err(env_err)?;
            Ok((
                f32_bytes(py, &s.obs.observation),
                f32_bytes(py, &s.obs.achieved_goal),
                f32_bytes(py, &s.obs.desired_goal),
                s.reward,
                s.success,
                s.terminated,
                s.truncated,
            ))
        })
    }

    /// The env's own reward for each of n goal pairs (row-major n x goal_dim f32 bytes).
    fn compute_reward<'py>(
        &self,
        py: Python<'py>,
        achieved: &[u8],
        desired: &[u8],
    ) -> PyResult<Bound<'py, PyBytes>> {
        guarded(|| {
            let dim = self.env.goal_dim();
            let a = f32s_from_bytes(achieved, "achieved_goal")?;
            let d = f32s_from_bytes(desired, "desired_goal")?;
            if a.len() != d.len() || !a.len().is_multiple_of(dim) {
                return Err(PyValueError::new_err(format!(
                    "achieved_goal has {} values and desired_goal {}: both need the same number \
                     of goals of {dim} values",
                    a.len(),
                    d.len()
                )));
            }
            let rewards: Vec<f32> = a
                .chunks_exact(dim)
                .zip(d.chunks_exact(dim))
                .map(|(a, d)| self.env.compute_reward(a, d))
                .collect();
            Ok(f32_bytes(py, &rewards))
        })
    }

    /// Digest of the full simulator state (what saved episodes record after each step).
    fn state_digest(&self) -> u64 {
        self.env.state_digest()
    }

    /// Steps taken in the current episode.
    fn steps(&self) -> usize {
        self.env.steps()
    }

    /// Names of the scene's cameras, in model order.
    fn cameras(&self) -> Vec<String> {
        let m = self.env.model();
        (0..m.ncam())
            .filter_map(|i| m.name(panda_rl::mujoco::ObjType::Camera, i))
            .collect()
    }

    /// The camera `render` uses without a name (the scene's `task` camera).
    fn default_camera(&self) -> Option<String> {
        default_camera(self.env.model())
    }

    /// One RGB frame of the current state: (height, width, bytes), through the offscreen
    /// (EGL) renderer `runner replay --render` uses.
    #[pyo3(signature = (camera=None))]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        camera: Option<&str>,
    ) -> PyResult<(usize, usize, Bound<'py, PyBytes>)> {
        guarded(|| {
            let err = |e: panda_rl::mujoco::MjError| PyRuntimeError::new_err(e.to_string());
            if self.renderer.is_none() {
                self.renderer = Some(Renderer::new(self.env.model()).map_err(err)?);
            }
            let renderer = self.renderer.as_mut().expect("made above");
            let (width, height) = renderer.size();
            let rgb = renderer.render(self.env.data(), camera).map_err(err)?;
            Ok((height, width, PyBytes::new(py, &rgb)))
        })
    }
}

/// A seed for stream `label`/`index` of run seed `seed` (`panda_rl::rng::derive_seed`).
#[pyfunction]
fn derive_seed(seed: u64, label: &str, index: u64) -> u64 {
    panda_rl::rng::derive_seed(seed, label, index)
}

/// Every task name, studies first, debug tasks last.
#[pyfunction]
fn task_names() -> Vec<&'static str> {
    panda_rl::env::tasks::NAMES.to_vec()
}

/// The episodes a run saved (`<run>/episodes.bin`), as dicts; arrays as f32 bytes.
#[pyfunction]
fn read_saved_episodes<'py>(py: Python<'py>, path: &str) -> PyResult<Vec<Bound<'py, PyDict>>> {
    guarded(|| {
        let episodes = read_episodes(std::path::Path::new(path)).map_err(PyValueError::new_err)?;
        episodes
            .iter()
            .map(|ep| {
                let d = PyDict::new(py);
                let kind = match ep.kind {
                    EpisodeKind::Train => "train",
                    EpisodeKind::Eval => "eval",
                };
                d.set_item("kind", kind)?;
                d.set_item("episode", ep.episode)?;
                d.set_item("eval_index", ep.eval_index)?;
                d.set_item("task", &ep.task)?;
                d.set_item("seed", ep.seed)?;
                d.set_item("action_dim", ep.action_dim)?;
                d.set_item("actions", f32_bytes(py, &ep.actions))?;
                d.set_item("rewards", f32_bytes(py, &ep.rewards))?;
                d.set_item("digests", ep.digests.clone())?;
                d.set_item("goal_dim", ep.goal_dim)?;
                d.set_item("achieved_goals", f32_bytes(py, &ep.achieved_goals))?;
                d.set_item("success", ep.success)?;
                Ok(d)
            })
            .collect()
    })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RawEnv>()?;
    m.add_function(wrap_pyfunction!(derive_seed, m)?)?;
    m.add_function(wrap_pyfunction!(task_names, m)?)?;
    m.add_function(wrap_pyfunction!(read_saved_episodes, m)?)?;
    Ok(())
}
