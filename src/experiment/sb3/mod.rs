//! `implementation: sb3`: stable-baselines3's own TD3, SAC or PPO trained on our env through
//! the `panda_rl` Python package, under the same run-folder contract as our learners.
//!
//! `runner train` (and so a local sweep's children and a Slurm array task) checks the spec,
//! takes `train.lock` and then supervises `python -m panda_rl.sb3_train` (in `.venv-sb3`, made by
//! `scripts/setup.sh --sb3`; `$PANDA_RL_SB3_PYTHON` names another interpreter). The Python side
//! only learns: it reads the run (JSON on its stdin), and reports each training episode, each
//! evaluation and each checkpoint's state as JSON lines on its stdout. This process writes
//! every file of the folder as [`crate::experiment::run`] does, with the same formats, lock
//! checks, `checkpoint.none` and atomic `checkpoint.bin` (the Python state is one of its
//! sections, beside the logs' lengths), and forwards SIGTERM/SIGINT/SIGHUP to the child, which
//! checkpoints at the end of its episode. A resumed run continues from its checkpoint with no
//! lost or doubled row, but not bit for bit as ours do (SB3's next action is drawn before the
//! checkpoint).

use super::sb3_keys as keys;
mod supervise;

pub use supervise::train;

use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Command, Stdio};

/// The command that makes SB3's environment.
pub const INSTALL: &str = "scripts/setup.sh --sb3";

/// Version of the JSON-lines protocol between this process and `panda_rl.sb3_train`.
pub const PROTOCOL: u64 = 1;

/// The environment variable naming the Python interpreter with SB3 and panda_rl.
pub const PYTHON_VAR: &str = "PANDA_RL_SB3_PYTHON";

/// `$PANDA_RL_SB3_PYTHON`, else the crate's `.venv-sb3/bin/python`.
pub fn python() -> PathBuf {
    std::env::var_os(PYTHON_VAR)
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.venv-sb3/bin/python"))
        })
}

/// What `python -m panda_rl.sb3_train --check` reports.
#[derive(Debug, Clone, Deserialize)]
pub struct Check {
    pub protocol: u64,
    /// Python, stable-baselines3, torch, gymnasium, numpy, panda_rl.
    pub versions: BTreeMap<String, String>,
    /// Constructor arguments of the installed SB3's TD3, SAC and PPO, and their defaults.
    pub arguments: BTreeMap<String, Vec<(String, serde_json::Value)>>,
}

/// The interpreter, or an error naming the command that installs it.
pub fn require_python() -> Result<PathBuf> {
    let py = python();
    let from = if std::env::var_os(PYTHON_VAR).is_some_and(|v| !v.is_empty()) {
        format!("${PYTHON_VAR}")
    } else {
        "the default".into()
    };
    if !py.exists() {
        bail!(
            "an implementation: sb3 variant needs stable-baselines3's Python environment, but \
             {} ({from}) does not exist: make it with `{INSTALL}` (or point {PYTHON_VAR} at a \
             Python with stable-baselines3 {} and the panda_rl package)",
            py.display(),
            keys::SB3_VERSION
        );
    }
    Ok(py)
}

/// Makes sure SB3's environment is there and is the one this runner speaks to; the error says
/// which command installs it.
pub fn preflight() -> Result<Check> {
    let py = require_python()?;
    let out = Command::new(&py)
        .args(["-m", "panda_rl.sb3_train", "--check"])
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("cannot run {}", py.display()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        bail!(
            "{} cannot train stable-baselines3 runs ({}: {last}): make its environment with \
             `{INSTALL}`",
            py.display(),
            out.status
        );
    }
    let check: Check = serde_json::from_slice(&out.stdout).with_context(|| {
        format!(
            "{} -m panda_rl.sb3_train --check printed no report",
            py.display()
        )
    })?;
    if check.protocol != PROTOCOL {
        bail!(
            "the panda_rl package in {} speaks protocol {}, this runner {PROTOCOL}: rebuild it \
             with `{INSTALL}`",
            py.display(),
            check.protocol
        );
    }
    let have = check
        .versions
        .get("stable_baselines3")
        .map_or("none", String::as_str);
    if have != keys::SB3_VERSION {
        bail!(
            "{} has stable-baselines3 {have}, this runner's keys are {}'s: reinstall it with \
             `{INSTALL}`",
            py.display(),
            keys::SB3_VERSION
        );
    }
    Ok(check)
}

/// Whether any of `specs` trains with SB3.
pub fn any_sb3<'a>(specs: impl IntoIterator<Item = &'a super::spec::RunSpec>) -> bool {
    specs
        .into_iter()
        .any(|s| s.implementation == super::spec::Implementation::Sb3)
}

/// Trains the run in `dir` with the implementation its spec names: ours
/// ([`crate::experiment::run::train`]) or SB3's ([`train`]).
pub fn train_any(
    dir: &std::path::Path,
    opts: &super::run::TrainOptions,
) -> Result<super::run::Outcome> {
    let rd = crate::store::run_folder::RunDir::new(dir);
    let spec = super::spec::RunSpec::load(&rd.spec())?;
    match spec.implementation {
        super::spec::Implementation::PandaRl => super::run::train(dir, opts),
        super::spec::Implementation::Sb3 => train(dir, opts),
    }
}
