//! `runner collapse-check <folder>...`: the collapse warning (the code that runs live, see
//! `experiment::collapse`) replayed over finished runs' train.csv and eval.csv, against what
//! their success did: collapses flagged, how early, and runs flagged that did not collapse.

use super::emit;
use crate::experiment::collapse::{self, RunCheck};
use crate::experiment::monitor::read_rows;
use crate::store::run_folder::RunDir;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `<root>/<task>/<variant>/seed<k>` folders holding an eval.csv, sorted.
fn run_folders(root: &Path) -> Result<Vec<PathBuf>> {
    let list = |d: &Path| -> Result<Vec<PathBuf>> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d)
            .with_context(|| format!("cannot read {}", d.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        v.sort();
        Ok(v)
    };
    let mut runs = Vec::new();
    for task in list(root)? {
        for variant in list(&task)? {
            for seed in list(&variant)? {
                let named = seed
                    .file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("seed"));
                if named && seed.join("eval.csv").is_file() {
                    runs.push(seed);
                }
            }
        }
    }
    Ok(runs)
}

/// Replay the collapse warning over finished runs (<folder>/<task>/<variant>/seed<k>):
/// collapses flagged, how early, and runs flagged that did not collapse, per factor.
#[derive(clap::Args)]
pub struct CollapseCheckCommand {
    /// Sweep folders.
    #[arg(required = true)]
    folders: Vec<PathBuf>,
    /// Loss growth factors to try (repeatable; default 1.5, 2, 3, 5).
    #[arg(long = "factor")]
    factors: Vec<f64>,
}

/// The loss growth factors tried when none is given.
pub const DEFAULT_FACTORS: [f64; 4] = [1.5, 2.0, 3.0, 5.0];

impl CollapseCheckCommand {
    pub fn run(&self) -> Result<ExitCode> {
        let factors = if self.factors.is_empty() {
            &DEFAULT_FACTORS[..]
        } else {
            &self.factors
        };
        collapse_check(&self.folders, factors)
    }
}

pub fn collapse_check(folders: &[PathBuf], factors: &[f64]) -> Result<ExitCode> {
    emit(&check_text(folders, factors)?)?;
    Ok(ExitCode::SUCCESS)
}

/// What `runner collapse-check` prints: a summary row per factor, then per run the collapses
/// and warnings at each factor.
pub fn check_text(folders: &[PathBuf], factors: &[f64]) -> Result<String> {
    let mut runs = Vec::new();
    for root in folders {
        for dir in run_folders(root)? {
            let rows = read_rows(&RunDir::new(&dir))?;
            let name = dir.strip_prefix(root).unwrap_or(&dir).display().to_string();
            let label = format!("{}/{name}", root.display());
            runs.push((label, rows));
        }
    }
    let checks: Vec<Vec<RunCheck>> = factors
        .iter()
        .map(|&f| {
            runs.iter()
                .map(|(_, (t, e))| collapse::check(f, t, e))
                .collect()
        })
        .collect();
    let mut out = String::from(
        "| factor | collapses flagged | flagged before the success left its peak | lead (episodes) \
         | flagged without a collapse |\n|---|---|---|---|---|\n",
    );
    for (f, cs) in factors.iter().zip(&checks) {
        let collapsed: Vec<&RunCheck> = cs.iter().filter(|c| c.collapsed()).collect();
        let flagged = collapsed.iter().filter(|c| c.warning.is_some()).count();
        let mut leads: Vec<i64> = collapsed.iter().filter_map(|c| c.lead()).collect();
        leads.sort();
        let early = leads.iter().filter(|&&l| l > 0).count();
        let quiet = cs.iter().filter(|c| !c.collapsed()).count();
        let false_alarms = cs
            .iter()
            .filter(|c| !c.collapsed() && c.warning.is_some())
            .count();
        let leads: Vec<String> = leads.iter().map(i64::to_string).collect();
        out.push_str(&format!(
            "| {f} | {flagged} of {} | {early} | {} | {false_alarms} of {quiet} |\n",
            collapsed.len(),
            if leads.is_empty() {
                "-".into()
            } else {
                leads.join(", ")
            }
        ));
    }
    out.push_str(&format!(
        "\n{} runs; a collapse: the smoothed success fell more than {} below an earlier peak \
         (window {}); it left its peak at the last evaluation within 0.05 of it.\n\
         Per run (collapsed or flagged): fall, left its peak at; warning episode (ratio) per factor\n",
        runs.len(),
        collapse::COLLAPSE_FALL,
        collapse::WINDOW
    ));
    for (i, (label, _)) in runs.iter().enumerate() {
        let any = checks.iter().any(|cs| cs[i].warning.is_some());
        let c0 = &checks[0][i];
        if !c0.collapsed() && !any {
            continue;
        }
        let warned: Vec<String> = factors
            .iter()
            .zip(&checks)
            .map(|(f, cs)| match cs[i].warning {
                Some(w) => format!("x{f}: {} (x{:.1})", w.episode, w.ratio),
                None => format!("x{f}: -"),
            })
            .collect();
        out.push_str(&format!(
            "{label}: {} fall {:.2}, left its peak at {}; {}\n",
            if c0.collapsed() {
                "collapsed,"
            } else {
                "no collapse,"
            },
            c0.fall,
            c0.left_peak.map_or("-".into(), |e| e.to_string()),
            warned.join(", ")
        ));
    }
    Ok(out)
}
