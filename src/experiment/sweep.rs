//! Sweeps: a grid of (task x variant x seed) expanded from one YAML file into run folders
//! `<out>/<task>/<variant>/seed<k>/`, run by a local process pool (or Slurm, see `slurm.rs`).

use super::spec::{default_checkpoint_every, EvalSpec, RunSpec, SaveEpisodesSpec, Scenes};
use crate::env::default_max_steps;
use crate::store::run_folder::{RunDir, RunState, Status};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod expand;
mod merge;

use expand::{
    check_name_and_tasks, check_report, check_variant_names, expand_variants, grid_runs, seed_list,
};

/// One algorithm variant: an algorithm with hyperparameter overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    pub algorithm: String,
    /// `sb3`: stable-baselines3's learner instead of ours (see `spec::Implementation`).
    #[serde(default)]
    pub implementation: super::spec::Implementation,
    #[serde(default)]
    pub hyperparameters: Option<serde_yaml::Value>,
    /// Hyperparameter key -> values: one variant per combination (see `grid.rs`).
    #[serde(default)]
    pub grid: Option<serde_yaml::Mapping>,
    /// The env appends a copy of the desired goal to the observation (`EnvConfig`'s
    /// `goal_in_observation`), for this variant's runs on every task.
    #[serde(default)]
    pub goal_in_observation: bool,
    /// The sparse reward's values for this variant's runs (`EnvConfig`'s `reward`).
    #[serde(default)]
    pub reward: crate::env::Reward,
    /// Whether success ends this variant's episodes (`EnvConfig`'s `success_ends_episode`).
    #[serde(default = "default_true")]
    pub success_ends_episode: bool,
    /// The env appends a copy of the achieved goal to the observation (`EnvConfig`'s
    /// `achieved_goal_in_observation`), as SB3's policies see it.
    #[serde(default)]
    pub achieved_goal_in_observation: bool,
}

fn default_true() -> bool {
    true
}

/// Where an expanded variant came from: its sweep-file variant and grid keys.
#[derive(Debug, Clone, PartialEq)]
pub struct GridOrigin {
    pub variant: String,
    pub keys: Vec<String>,
}

/// Per-task settings that override the sweep's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TaskSettings {
    #[serde(default)]
    pub max_steps: Option<usize>,
    #[serde(default)]
    pub eps: Option<f64>,
    #[serde(default)]
    pub episodes: Option<u64>,
    #[serde(default)]
    pub gripper: Option<crate::env::Gripper>,
}

/// Seeds as a list, or a count meaning 0..count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

/// The sweep file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Names the study in reports.
    pub name: String,
    /// Output folder (relative paths are relative to the current directory).
    pub out: PathBuf,
    pub tasks: Vec<String>,
    /// Variant name -> algorithm and overrides; in the order given.
    pub variants: serde_yaml::Mapping,
    pub seeds: Seeds,
    pub episodes: u64,
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    #[serde(default)]
    pub eps: Option<f64>,
    /// Gripper action mode for every task (task_settings may override it).
    #[serde(default)]
    pub gripper: Option<crate::env::Gripper>,
    #[serde(default)]
    pub eval: EvalSpec,
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: u64,
    #[serde(default)]
    pub save_episodes: SaveEpisodesSpec,
    /// TensorBoard files and the collapse warning, for every run.
    #[serde(default)]
    pub monitor: super::spec::MonitorSpec,
    /// Overrides per task name.
    #[serde(default)]
    pub task_settings: std::collections::BTreeMap<String, TaskSettings>,
    /// Report settings.
    #[serde(default)]
    pub report: ReportSpec,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportSpec {
    /// Success rate that counts as "solved" for episodes-to-threshold.
    #[serde(default = "default_threshold")]
    pub threshold: f64,
    /// The variant others are compared with (default: the first).
    #[serde(default)]
    pub baseline: Option<String>,
    /// Rolling window for smoothing each seed's evaluation curve.
    #[serde(default = "default_window")]
    pub window: usize,
    /// Stratified bootstrap resamples for the aggregate statistics' intervals.
    #[serde(default = "default_resamples")]
    pub resamples: usize,
    /// Seed of the bootstrap's resampling.
    #[serde(default)]
    pub bootstrap_seed: u64,
}

/// Most resamples a report accepts (an interval needs far fewer).
pub const MAX_RESAMPLES: usize = 1_000_000;

fn default_threshold() -> f64 {
    0.8
}
fn default_window() -> usize {
    5
}
fn default_resamples() -> usize {
    10_000
}

impl Default for ReportSpec {
    fn default() -> Self {
        ReportSpec {
            threshold: default_threshold(),
            baseline: None,
            window: default_window(),
            resamples: default_resamples(),
            bootstrap_seed: 0,
        }
    }
}

/// One cell of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridRun {
    /// Position in the full grid (the Slurm array index).
    pub index: usize,
    pub spec: RunSpec,
    pub dir: PathBuf,
}

/// A validated sweep and its expanded grid.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub spec: SweepSpec,
    pub source: PathBuf,
    /// The sweep file's bytes as read (once): the grid, the digest and the copy come from them.
    pub text: String,
    pub out: PathBuf,
    /// Variant names in order, grids expanded.
    pub variants: Vec<String>,
    /// The expanded variants' origins (variant name -> sweep-file variant and grid keys).
    pub origins: std::collections::BTreeMap<String, GridOrigin>,
    pub runs: Vec<GridRun>,
}

fn err(path: &str, key: &str, message: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{path}: {key}: {message}")
}

impl Sweep {
    /// Reads, validates and expands a sweep file. Nothing is written.
    pub fn load(path: &Path, out_override: Option<&Path>) -> Result<Sweep> {
        Sweep::load_with(path, out_override, Scenes::Load)
    }

    /// [`Sweep::load`] without building the tasks' envs, so without their MJCF files: for
    /// commands that only read the run folders (`sweep status`, `report`).
    pub fn load_to_read(path: &Path, out_override: Option<&Path>) -> Result<Sweep> {
        Sweep::load_with(path, out_override, Scenes::Skip)
    }

    fn load_with(path: &Path, out_override: Option<&Path>, scenes: Scenes) -> Result<Sweep> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read sweep file {shown}"))?;
        Sweep::parse_with(&text, &shown, path, out_override, scenes)
    }

    pub fn parse(
        text: &str,
        shown: &str,
        source: &Path,
        out_override: Option<&Path>,
    ) -> Result<Sweep> {
        Sweep::parse_with(text, shown, source, out_override, Scenes::Load)
    }

    fn parse_with(
        text: &str,
        shown: &str,
        source: &Path,
        out_override: Option<&Path>,
        scenes: Scenes,
    ) -> Result<Sweep> {
        let spec: SweepSpec = merge::read(text, shown)?;
        check_name_and_tasks(&spec, shown)?;
        let seeds = seed_list(&spec.seeds, shown)?;
        let (variants, origins) = expand_variants(&spec.variants, shown)?;
        check_variant_names(&variants, &origins, shown)?;
        check_report(&spec.report, &variants, &origins, shown)?;
        let out = out_override
            .map(Path::to_path_buf)
            .unwrap_or_else(|| spec.out.clone());
        if out.as_os_str().is_empty() {
            return Err(err(shown, "out", "must name a folder"));
        }
        let runs = grid_runs(&spec, &variants, &origins, &seeds, &out, shown, scenes)?;
        Ok(Sweep {
            spec,
            source: source.to_path_buf(),
            text: text.to_string(),
            out,
            variants: variants.into_iter().map(|(n, _)| n).collect(),
            origins,
            runs,
        })
    }

    /// Refuses the sweep when a run folder holds a different spec than the grid says.
    pub fn check_existing(&self) -> Result<()> {
        for r in &self.runs {
            let p = RunDir::new(&r.dir).spec();
            if !crate::store::files::present(&p)? {
                continue;
            }
            let existing = RunSpec::load(&p).with_context(|| {
                format!(
                    "run folder {} holds an unreadable run.yaml",
                    r.dir.display()
                )
            })?;
            if existing != r.spec {
                bail!(
                    "{} holds a run with a different spec than {} now asks for ({}); \
                     refusing to touch it: restore the sweep file, use another `out`, or delete that folder",
                    r.dir.display(),
                    self.source.display(),
                    spec_difference(&existing, &r.spec)
                );
            }
        }
        Ok(())
    }

    /// Writes the run folders' `run.yaml` files and the sweep's own copy and index.
    pub fn materialise(&self) -> Result<()> {
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("cannot create {}", self.out.display()))?;
        for r in &self.runs {
            std::fs::create_dir_all(&r.dir)?;
            let p = RunDir::new(&r.dir).spec();
            if !crate::store::files::present(&p)? {
                crate::store::files::write_atomic(&p, r.spec.to_yaml().as_bytes())?;
            }
        }
        crate::store::files::write_atomic(&self.out.join("sweep.yaml"), self.text.as_bytes())?;
        Ok(())
    }

    pub fn run_state(r: &GridRun) -> Option<Status> {
        Status::read(&RunDir::new(&r.dir).status())
    }

    pub fn is_finished(r: &GridRun) -> bool {
        Sweep::finished_by(r, Sweep::run_state(r).as_ref())
    }

    /// Whether `status` (the run's status file, already read) says `r` is done with every
    /// episode.
    pub fn finished_by(r: &GridRun, status: Option<&Status>) -> bool {
        status.is_some_and(|s| s.state == RunState::Done && s.episode >= r.spec.episodes)
    }
}

/// The first top-level key where two specs differ, for messages.
fn spec_difference(a: &RunSpec, b: &RunSpec) -> String {
    let va = serde_yaml::to_value(a).unwrap_or_default();
    let vb = serde_yaml::to_value(b).unwrap_or_default();
    if let (Some(ma), Some(mb)) = (va.as_mapping(), vb.as_mapping()) {
        for (k, x) in ma {
            if mb.get(k) != Some(x) {
                let key = k.as_str().unwrap_or("?");
                let show = |v: Option<&serde_yaml::Value>| {
                    v.map(|v| {
                        serde_yaml::to_string(v)
                            .unwrap_or_default()
                            .trim()
                            .replace('\n', " ")
                    })
                    .unwrap_or_else(|| "missing".into())
                };
                return format!(
                    "{key}: {} there, {} in the sweep",
                    show(Some(x)),
                    show(mb.get(k))
                );
            }
        }
    }
    "specs differ".into()
}

/// What `--dry-run` prints.
pub fn dry_run_listing(sweep: &Sweep) -> String {
    let seeds: Vec<String> = sweep
        .runs
        .iter()
        .map(|r| r.spec.seed)
        .collect::<std::collections::BTreeSet<_>>()
        .iter()
        .map(u64::to_string)
        .collect();
    let mut out = format!(
        "sweep {}: {} tasks x {} variants x {} seeds = {} runs in {}\n",
        sweep.spec.name,
        sweep.spec.tasks.len(),
        sweep.variants.len(),
        seeds.len(),
        sweep.runs.len(),
        sweep.out.display()
    );
    out.push_str(&format!("tasks: {}\n", sweep.spec.tasks.join(", ")));
    out.push_str(&format!("variants: {}\n", sweep.variants.join(", ")));
    let mut grids: Vec<(&str, usize, &[String])> = Vec::new();
    for o in sweep.variants.iter().filter_map(|v| sweep.origins.get(v)) {
        match grids.iter_mut().find(|g| g.0 == o.variant) {
            Some(g) => g.1 += 1,
            None => grids.push((&o.variant, 1, &o.keys)),
        }
    }
    for (v, n, keys) in grids {
        out.push_str(&format!(
            "grid {v}: {n} combination{} of {}\n",
            if n == 1 { "" } else { "s" },
            keys.join(" x ")
        ));
    }
    out.push_str(&format!("seeds: {}\n", seeds.join(", ")));
    for r in &sweep.runs {
        let state = match Sweep::run_state(r) {
            Some(s) if Sweep::is_finished(r) => format!("finished ({} episodes)", s.episode),
            Some(s) => format!("{:?} at episode {}", s.state, s.episode).to_lowercase(),
            None => "new".into(),
        };
        out.push_str(&format!(
            "{:>4}  {}  {} {} episodes  [{state}]\n",
            r.index,
            r.dir.display(),
            r.spec.algorithm,
            r.spec.episodes
        ));
    }
    out
}
