//! The run-folder contract: what a run folder holds and where, `status.json` (what sweeps and
//! people poll) and `versions.json` (one [`Session`] per start or resume).
//!
//! The folder holds `run.yaml` (the resolved spec, the only input), `status.json`,
//! `train.csv`, `eval.csv`, `versions.json`, `checkpoint.bin`, `episodes.bin`, `train.log`,
//! `tb/` (TensorBoard's event file)
//! and, while a process trains it, `train.lock`. From a fresh start until its first checkpoint
//! it also holds `checkpoint.none`, which tells "never checkpointed" (start over: the seed
//! writes the same rows again) from "checkpoint lost" (refuse).

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// File names inside a run folder.
pub struct RunDir {
    pub root: PathBuf,
}

impl RunDir {
    pub fn new(root: &Path) -> Self {
        RunDir {
            root: root.to_path_buf(),
        }
    }
    pub fn spec(&self) -> PathBuf {
        self.root.join("run.yaml")
    }
    pub fn status(&self) -> PathBuf {
        self.root.join("status.json")
    }
    pub fn train_csv(&self) -> PathBuf {
        self.root.join("train.csv")
    }
    pub fn eval_csv(&self) -> PathBuf {
        self.root.join("eval.csv")
    }
    pub fn versions(&self) -> PathBuf {
        self.root.join("versions.json")
    }
    pub fn checkpoint(&self) -> PathBuf {
        self.root.join("checkpoint.bin")
    }
    /// Present from a fresh start until the first checkpoint is in place.
    pub fn no_checkpoint_yet(&self) -> PathBuf {
        self.root.join("checkpoint.none")
    }
    pub fn episodes(&self) -> PathBuf {
        self.root.join("episodes.bin")
    }
    pub fn log(&self) -> PathBuf {
        self.root.join("train.log")
    }
    pub fn lock(&self) -> PathBuf {
        self.root.join("train.lock")
    }
    /// TensorBoard's folder for this run (unless the spec turns it off).
    pub fn tb(&self) -> PathBuf {
        self.root.join("tb")
    }
    pub fn events(&self) -> PathBuf {
        self.tb().join(super::tensorboard::EVENTS_FILE)
    }
    /// Removes what killed writes left behind: `checkpoint.*.tmp` and `checkpoint.*.part`
    /// (`checkpoint.bin.<host>.<pid>.tmp`, the SB3 trainer's state files), never
    /// `checkpoint.bin` or `checkpoint.none`. Only the lock's holder writes these, so call it
    /// holding the lock.
    pub fn remove_stale_temps(&self) -> Result<()> {
        let listing = || format!("cannot list {}", self.root.display());
        for entry in std::fs::read_dir(&self.root).with_context(listing)? {
            let entry = entry.with_context(listing)?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let temp = name.starts_with("checkpoint.")
                && (name.ends_with(".tmp") || name.ends_with(".part"));
            if temp {
                super::files::remove_if_present(&entry.path())?;
            }
        }
        Ok(())
    }
}

/// [`RunDir::remove_stale_temps`] for a trainer that has just taken the lock: a failure is
/// only reported, since the leftovers are harmless.
pub fn clean_up_after_kills(rd: &RunDir) {
    if let Err(e) = rd.remove_stale_temps() {
        eprintln!(
            "warning: cannot remove leftover temporary files in {}: {e:#}",
            rd.root.display()
        );
    }
}

/// Who holds a lock: the Slurm task if any, the pid and the host.
pub fn holder_description() -> String {
    let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "?".into());
    let pid = std::process::id();
    match (var("SLURM_ARRAY_JOB_ID"), var("SLURM_ARRAY_TASK_ID")) {
        (Some(a), Some(i)) => format!(
            "slurm task {a}_{i} (job {}), pid {pid} on {host}",
            var("SLURM_JOB_ID").unwrap_or_else(|| "?".into())
        ),
        _ => format!("pid {pid} on {host}"),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunState {
    Running,
    Stopped,
    Done,
    Failed,
}

/// `status.json`: what a sweep or a person polls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    pub state: RunState,
    pub episode: u64,
    pub episodes: u64,
    pub env_steps: u64,
    /// Training success rate over the last 20 episodes.
    pub recent_success: f64,
    pub steps_per_second: f64,
    pub eta_seconds: f64,
    pub wall_seconds: f64,
    /// CPU time (user + system) of the run from its opening, summed over its sessions; a
    /// resume starts from the checkpoint's total (work a kill threw away drops out then).
    /// Absent when unknown: a run begun before this was recorded, or no `/proc`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_seconds: Option<f64>,
    #[serde(default)]
    pub reason: Option<String>,
    pub pid: u32,
    /// Placement retries the resets of this run needed (training and evaluation envs).
    #[serde(default)]
    pub reset_retries: u64,
    /// The last closed 50-episode block's training loss over the lowest block so far.
    #[serde(default)]
    pub loss_ratio: Option<f64>,
    /// Raised once the loss grew past the run's collapse factor while success was high.
    #[serde(default)]
    pub collapse_warning: Option<CollapseWarning>,
}

/// The collapse warning as status.json records it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CollapseWarning {
    /// The last episode of the loss block that raised it.
    pub episode: u64,
    /// That block's loss over the lowest block.
    pub ratio: f64,
}

/// Where a run stands: what [`Status::of`] derives status.json's numbers from.
pub struct Progress<'a> {
    pub episode: u64,
    pub episodes: u64,
    pub env_steps: u64,
    pub wall_seconds: f64,
    /// Success of the most recent training episodes.
    pub recent: &'a VecDeque<bool>,
}

impl Status {
    /// The status of a run at `p`: its recent success rate, and the ETA at its mean episode
    /// time so far (no reset retries, no loss watch: callers that have them set them).
    pub fn of(
        state: RunState,
        p: Progress,
        steps_per_second: f64,
        reason: Option<String>,
    ) -> Status {
        let recent = if p.recent.is_empty() {
            0.0
        } else {
            p.recent.iter().filter(|&&x| x).count() as f64 / p.recent.len() as f64
        };
        let per_episode = if p.episode > 0 {
            p.wall_seconds / p.episode as f64
        } else {
            0.0
        };
        Status {
            state,
            episode: p.episode,
            episodes: p.episodes,
            env_steps: p.env_steps,
            recent_success: recent,
            steps_per_second,
            eta_seconds: per_episode * p.episodes.saturating_sub(p.episode) as f64,
            wall_seconds: p.wall_seconds,
            cpu_seconds: None,
            reason,
            pid: std::process::id(),
            reset_retries: 0,
            loss_ratio: None,
            collapse_warning: None,
        }
    }

    pub fn read(path: &Path) -> Option<Status> {
        serde_json::from_slice(&std::fs::read(path).ok()?).ok()
    }
}

/// One session's versions, appended to `versions.json` whenever a run starts or resumes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Session {
    pub from_episode: u64,
    pub versions: Versions,
    /// Hash of every MJCF file the scene uses (path relative to the MJCF folder -> hash).
    pub mjcf: Vec<(String, String)>,
}

pub fn write_status(rd: &RunDir, status: &Status) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(status)?;
    bytes.push(b'\n');
    // Status is advisory and rewritten every episode: rename for atomicity, skip the fsync.
    let tmp = rd
        .root
        .join(format!("status.json.{}.tmp", super::lock::process_suffix()));
    let res = std::fs::write(&tmp, &bytes).and_then(|()| std::fs::rename(&tmp, rd.status()));
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        // On a full disk (or quota) rewriting the existing file in place needs no new blocks.
        if !super::files::is_out_of_space(&e) || !rewrite_in_place(&rd.status(), &bytes) {
            return Err(e).with_context(|| format!("cannot write {}", rd.status().display()));
        }
    }
    Ok(())
}

fn rewrite_in_place(path: &Path, bytes: &[u8]) -> bool {
    use std::os::unix::fs::FileExt;
    let Ok(f) = std::fs::OpenOptions::new().write(true).open(path) else {
        return false;
    };
    f.write_all_at(bytes, 0)
        .and_then(|()| f.set_len(bytes.len() as u64))
        .is_ok()
}

/// The versions a result depends on, recorded with every run (`versions.json`; gathered by
/// `system::versions`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Versions {
    pub panda_rl: String,
    pub git_commit: String,
    pub mujoco: String,
    pub libtorch: String,
    pub blas: String,
    /// The CPU paths in use: the RBF kernel's instruction set and whether LibTorch can run
    /// bf16 products in hardware (empty in sessions recorded before this field existed); a run
    /// whose learner has a `precision` adds "; layers f32" or "; layers bf16".
    #[serde(default)]
    pub cpu: String,
    /// A stable-baselines3 run's Python side: Python, stable-baselines3, torch, gymnasium,
    /// numpy and panda_rl versions (absent for our learners' runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub python: Option<std::collections::BTreeMap<String, String>>,
}

impl Versions {
    /// "git 'a' -> 'b'; cpu 'x' -> 'y'": each field that differs from `old`'s.
    pub fn changes_from(&self, old: &Versions) -> String {
        let fields = [
            ("panda_rl", &old.panda_rl, &self.panda_rl),
            ("git", &old.git_commit, &self.git_commit),
            ("MuJoCo", &old.mujoco, &self.mujoco),
            ("LibTorch", &old.libtorch, &self.libtorch),
            ("BLAS", &old.blas, &self.blas),
            ("cpu", &old.cpu, &self.cpu),
        ];
        let mut changes: Vec<String> = fields
            .iter()
            .filter(|(_, a, b)| a != b)
            .map(|(name, a, b)| format!("{name} '{a}' -> '{b}'"))
            .collect();
        if old.python != self.python {
            changes.push("the Python side's versions".into());
        }
        changes.join("; ")
    }
}
