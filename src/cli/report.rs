//! `runner report FOLDER`: a sweep folder's curves, tables and figures in `<folder>/report/`.

use crate::experiment::{report, sweep};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Turn a sweep folder into curves with 95% intervals, tables and figures (in <folder>/report/).
#[derive(clap::Args)]
pub struct ReportCommand {
    /// The sweep's output folder (it holds sweep.yaml).
    folder: PathBuf,
    /// Bootstrap resamples for the aggregate statistics' intervals (default: the sweep
    /// file's report.resamples, else 10000).
    #[arg(long)]
    resamples: Option<usize>,
    /// Seed of the bootstrap (default: the sweep file's report.bootstrap_seed, else 0).
    #[arg(long)]
    bootstrap_seed: Option<u64>,
}

impl ReportCommand {
    pub fn run(&self) -> anyhow::Result<ExitCode> {
        report(&self.folder, self.resamples, self.bootstrap_seed)
    }
}

/// `runner report`: prints where the summary is.
pub fn report(
    folder: &Path,
    resamples: Option<usize>,
    bootstrap_seed: Option<u64>,
) -> anyhow::Result<ExitCode> {
    let dir = make_report(folder, resamples, bootstrap_seed)?;
    println!("report: {}", dir.join("summary.md").display());
    Ok(ExitCode::SUCCESS)
}

/// Builds and writes the report (also at the end of a local sweep); returns its folder.
pub fn make_report(
    folder: &Path,
    resamples: Option<usize>,
    bootstrap_seed: Option<u64>,
) -> anyhow::Result<PathBuf> {
    let sweep_file = folder.join("sweep.yaml");
    if !sweep_file.exists() {
        anyhow::bail!(
            "{} is not a sweep folder (no sweep.yaml; `runner sweep` writes one)",
            folder.display()
        );
    }
    let mut sw = sweep::Sweep::load_to_read(&sweep_file, Some(folder))?;
    if let Some(n) = resamples {
        if !(1..=sweep::MAX_RESAMPLES).contains(&n) {
            anyhow::bail!(
                "--resamples: must be between 1 and {}, got {n}",
                sweep::MAX_RESAMPLES
            );
        }
        sw.spec.report.resamples = n;
    }
    if let Some(s) = bootstrap_seed {
        sw.spec.report.bootstrap_seed = s;
    }
    let r = report::build(&sw)?;
    for note in r.runs.iter().flat_map(|x| &x.notes) {
        eprintln!("note: {note}");
    }
    report::write(&r, folder)
}
