//! The steps of [`Sweep::parse`](super::Sweep::parse): checking the sweep file's values and
//! expanding it into variants (grids expanded) and runs.

use super::{err, GridOrigin, GridRun, ReportSpec, Seeds, SweepSpec, VariantSpec, MAX_RESAMPLES};
use crate::experiment::spec::{is_safe_name, RunSpec, Scenes, SpecError};
use anyhow::Result;
use std::collections::BTreeMap;
use std::path::Path;

/// Variant names in order with their specs, grids expanded.
pub(super) type Variants = Vec<(String, VariantSpec)>;
/// Expanded variant name -> the sweep-file variant and grid keys it came from.
pub(super) type Origins = BTreeMap<String, GridOrigin>;

/// A name, and tasks that exist, each once, and task settings only for them.
pub(super) fn check_name_and_tasks(spec: &SweepSpec, shown: &str) -> Result<()> {
    if spec.name.is_empty() {
        return Err(err(shown, "name", "must not be empty"));
    }
    if spec.tasks.is_empty() {
        return Err(err(shown, "tasks", "list at least one task"));
    }
    for (i, t) in spec.tasks.iter().enumerate() {
        if !crate::env::tasks::NAMES.contains(&t.as_str()) {
            return Err(err(
                shown,
                &format!("tasks[{i}]"),
                format!(
                    "unknown task '{t}' (valid tasks: {})",
                    crate::env::tasks::NAMES.join(", ")
                ),
            ));
        }
        if spec.tasks[..i].contains(t) {
            return Err(err(
                shown,
                &format!("tasks[{i}]"),
                format!("'{t}' is listed twice"),
            ));
        }
    }
    for name in spec.task_settings.keys() {
        if !spec.tasks.contains(name) {
            return Err(err(
                shown,
                &format!("task_settings.{name}"),
                "names a task that is not in `tasks`",
            ));
        }
    }
    Ok(())
}

/// The seeds to run: at least one, none twice.
pub(super) fn seed_list(seeds: &Seeds, shown: &str) -> Result<Vec<u64>> {
    const MAX_SEEDS: u64 = 10_000;
    let seeds: Vec<u64> = match seeds {
        Seeds::Count(n) if *n > MAX_SEEDS => {
            return Err(err(
                shown,
                "seeds",
                format!("{n} seeds is more than {MAX_SEEDS}: list them if you mean it"),
            ))
        }
        Seeds::Count(n) => (0..*n).collect(),
        Seeds::List(v) => v.clone(),
    };
    if seeds.is_empty() {
        return Err(err(shown, "seeds", "give at least one seed"));
    }
    for (i, s) in seeds.iter().enumerate() {
        if seeds[..i].contains(s) {
            return Err(err(shown, "seeds", format!("seed {s} is listed twice")));
        }
    }
    Ok(seeds)
}

/// Reads each variant and expands its grid into one variant per combination.
pub(super) fn expand_variants(
    spec_variants: &serde_yaml::Mapping,
    shown: &str,
) -> Result<(Variants, Origins)> {
    if spec_variants.is_empty() {
        return Err(err(shown, "variants", "define at least one variant"));
    }
    let mut variants: Variants = Vec::new();
    let mut origins: Origins = Default::default();
    for (k, v) in spec_variants {
        let name = k
            .as_str()
            .ok_or_else(|| err(shown, "variants", "variant names must be strings"))?
            .to_string();
        if !is_safe_name(&name) {
            return Err(err(
                shown,
                &format!("variants.{name}"),
                "a variant name must be letters, digits, '_', '-' or '.' (it names a folder)",
            ));
        }
        let vs: VariantSpec = serde_yaml::from_value(v.clone())
            .map_err(|e| err(shown, &format!("variants.{name}"), e))?;
        let Some(grid) = &vs.grid else {
            variants.push((name, vs));
            continue;
        };
        let combos = crate::experiment::grid::expand(&name, vs.hyperparameters.as_ref(), grid)
            .map_err(|(key, m)| err(shown, &format!("variants.{name}.{key}"), m))?;
        let keys: Vec<String> = grid
            .keys()
            .filter_map(|k| k.as_str().map(str::to_string))
            .collect();
        for c in combos {
            origins.insert(
                c.name.clone(),
                GridOrigin {
                    variant: name.clone(),
                    keys: keys.clone(),
                },
            );
            variants.push((
                c.name,
                VariantSpec {
                    hyperparameters: Some(c.hyperparameters),
                    grid: None,
                    ..vs.clone()
                },
            ));
        }
    }
    Ok((variants, origins))
}

/// No two variants (grids expanded) share a name.
pub(super) fn check_variant_names(
    variants: &Variants,
    origins: &Origins,
    shown: &str,
) -> Result<()> {
    for (i, (name, _)) in variants.iter().enumerate() {
        if variants[..i].iter().any(|(n, _)| n == name) {
            let from = origins.get(name).map_or_else(
                || format!("variants.{name}"),
                |o| format!("variants.{}.grid", o.variant),
            );
            return Err(err(
                shown,
                &from,
                format!("makes a variant named '{name}', which another variant already has"),
            ));
        }
    }
    Ok(())
}

/// The report settings: a threshold the report can compare exactly, a window, a resample
/// count in range and a baseline that is one of the variants.
pub(super) fn check_report(
    r: &ReportSpec,
    variants: &Variants,
    origins: &Origins,
    shown: &str,
) -> Result<()> {
    if !(r.threshold > 0.0 && r.threshold <= 1.0) {
        return Err(err(shown, "report.threshold", "must be in (0, 1]"));
    }
    if crate::experiment::stats::Threshold::exact(r.threshold).is_none() {
        return Err(err(
            shown,
            "report.threshold",
            "must have at most 6 decimals (the report compares it exactly)",
        ));
    }
    if r.window == 0 {
        return Err(err(shown, "report.window", "must be at least 1"));
    }
    if !(1..=MAX_RESAMPLES).contains(&r.resamples) {
        return Err(err(
            shown,
            "report.resamples",
            format!("must be between 1 and {MAX_RESAMPLES}"),
        ));
    }
    if let Some(b) = &r.baseline {
        if !variants.iter().any(|(n, _)| n == b) {
            return Err(err(
                shown,
                "report.baseline",
                match variants
                    .iter()
                    .find(|(n, _)| origins.get(n).is_some_and(|o| &o.variant == b))
                {
                    Some((first, _)) => {
                        format!("'{b}' has a grid: name one of its combinations, e.g. '{first}'")
                    }
                    None => format!("'{b}' is not a variant"),
                },
            ));
        }
    }
    Ok(())
}

/// Every (task, variant, seed) run in grid order, each spec resolved.
pub(super) fn grid_runs(
    spec: &SweepSpec,
    variants: &Variants,
    origins: &Origins,
    seeds: &[u64],
    out: &Path,
    shown: &str,
    scenes: Scenes,
) -> Result<Vec<GridRun>> {
    let mut runs = Vec::new();
    for task in &spec.tasks {
        let ts = spec.task_settings.get(task).cloned().unwrap_or_default();
        for (vname, v) in variants {
            for &seed in seeds {
                let rs = run_spec(spec, task, &ts, vname, v, seed);
                let rs = rs.resolve_with(shown, scenes).map_err(|e| {
                    let from = Origin {
                        task,
                        settings: &ts,
                        variant: vname,
                        grid: origins.get(vname),
                    };
                    from.locate(e, shown)
                })?;
                let dir = out.join(task).join(vname).join(format!("seed{seed}"));
                runs.push(GridRun {
                    index: runs.len(),
                    spec: rs,
                    dir,
                });
            }
        }
    }
    Ok(runs)
}

/// One run's spec as the sweep file sets it (not yet resolved).
fn run_spec(
    spec: &SweepSpec,
    task: &str,
    ts: &super::TaskSettings,
    vname: &str,
    v: &VariantSpec,
    seed: u64,
) -> RunSpec {
    RunSpec {
        task: task.to_string(),
        variant: vname.to_string(),
        algorithm: v.algorithm.clone(),
        implementation: v.implementation,
        seed,
        episodes: ts.episodes.unwrap_or(spec.episodes),
        max_steps: ts.max_steps.unwrap_or(spec.max_steps),
        eps: ts.eps.or(spec.eps),
        gripper: ts.gripper.or(spec.gripper).unwrap_or_default(),
        goal_in_observation: v.goal_in_observation,
        reward: v.reward,
        success_ends_episode: v.success_ends_episode,
        achieved_goal_in_observation: v.achieved_goal_in_observation,
        eval: spec.eval.clone(),
        checkpoint_every: spec.checkpoint_every,
        save_episodes: spec.save_episodes.clone(),
        monitor: spec.monitor.clone(),
        hyperparameters: v
            .hyperparameters
            .clone()
            .unwrap_or(serde_yaml::Value::Mapping(Default::default())),
    }
}

/// Where a run's values came from in the sweep file, to point an error at the key.
struct Origin<'a> {
    task: &'a str,
    settings: &'a super::TaskSettings,
    variant: &'a str,
    grid: Option<&'a GridOrigin>,
}

impl Origin<'_> {
    /// A run spec's error, pointed at the sweep key the value came from.
    fn locate(&self, e: SpecError, shown: &str) -> anyhow::Error {
        let (key, message) = match e {
            SpecError::Invalid {
                key: Some(key),
                message,
                ..
            } => (key, message),
            e => return anyhow::Error::new(e),
        };
        let (task, ts, vname) = (self.task, self.settings, self.variant);
        let key = key.as_str();
        let rest = format!("{key}: {message}");
        let from_task = match key {
            "max_steps" => ts.max_steps.is_some(),
            "eps" => ts.eps.is_some(),
            "episodes" => ts.episodes.is_some(),
            _ => false,
        };
        let origin = self.grid;
        let grid_key = origin.and_then(|o| {
            o.keys.iter().find(|k| {
                let full = format!("hyperparameters.{k}");
                key == full || key.starts_with(&format!("{full}."))
            })
        });
        if let (Some(o), Some(k)) = (origin, grid_key) {
            anyhow::anyhow!(
                "{shown}: variants.{}.grid.{k}: {message} (in {vname})",
                o.variant
            )
        } else if let Some(o) = origin {
            anyhow::anyhow!("{shown}: variants.{}.{rest} (in {vname})", o.variant)
        } else if key.starts_with("hyperparameters")
            || key == "algorithm"
            || key == "implementation"
        {
            anyhow::anyhow!("{shown}: variants.{vname}.{rest}")
        } else if from_task {
            anyhow::anyhow!("{shown}: task_settings.{task}.{rest}")
        } else {
            anyhow::anyhow!("{shown}: {rest}")
        }
    }
}
