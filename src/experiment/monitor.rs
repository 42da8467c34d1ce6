//! What a run shows while it trains beyond its CSVs: TensorBoard scalars in `<run>/tb/` and the
//! collapse warning ([`super::collapse`]). Tags start with the task (one TensorBoard section per
//! task); the run's folder, `<task>/<variant>/seed<k>/tb` under a sweep, names its curve, so
//! TensorBoard pointed at a sweep folder draws every variant's seeds in each task's charts.

use super::collapse::{CollapseWatch, Warning};
use super::spec::RunSpec;
use crate::store::csv::read_csv;
use crate::store::files::present;
use crate::store::run_folder::RunDir;
use crate::store::tensorboard::{now, EventLog};
use anyhow::{Context, Result};

pub struct Monitor {
    events: Option<EventLog>,
    pub watch: CollapseWatch,
    task: String,
}

/// A training episode's values, as its train.csv row has them.
pub struct TrainScalars {
    pub episode: u64,
    pub success: bool,
    pub ret: f64,
    pub length: usize,
    pub exploration: f64,
    pub mean_loss: f64,
    pub steps_per_second: f64,
    /// The learner's own diagnostics (name, mean over the episode's updates).
    pub diagnostics: Vec<(&'static str, f64)>,
}

/// train.csv's (episode, mean loss) and eval.csv's (episode, success rate) rows.
pub type Rows = (Vec<(u64, f64)>, Vec<(u64, f64)>);

/// Reads the rows the collapse watch needs from a run folder's CSVs (absent files: none).
pub fn read_rows(rd: &RunDir) -> Result<Rows> {
    let column = |path: &std::path::Path, name: &str| -> Result<Vec<(u64, f64)>> {
        if !present(path)? {
            return Ok(Vec::new());
        }
        let (header, rows) =
            read_csv(path).with_context(|| format!("cannot read {}", path.display()))?;
        let at = header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{} has no column {name}", path.display()))?;
        rows.iter()
            .map(|r| {
                let episode = r[0].parse().with_context(|| {
                    format!("{}: episode `{}` is not a number", path.display(), r[0])
                })?;
                Ok((episode, r[at].parse().unwrap_or(f64::NAN)))
            })
            .collect()
    };
    Ok((
        column(&rd.train_csv(), "mean_loss")?,
        column(&rd.eval_csv(), "success_rate")?,
    ))
}

impl Monitor {
    /// Opens the event file (its tail already cut back to the checkpoint) and rebuilds the
    /// collapse watch from the logs as they stand.
    pub fn open(rd: &RunDir, spec: &RunSpec) -> Result<Monitor> {
        let (train, evals) = read_rows(rd)?;
        let watch = super::collapse::replay(spec.monitor.collapse_factor, &train, &evals);
        let events = if spec.monitor.tensorboard {
            Some(
                EventLog::open(&rd.events())
                    .with_context(|| format!("cannot open {}", rd.events().display()))?,
            )
        } else {
            None
        };
        Ok(Monitor {
            events,
            watch,
            task: spec.task.clone(),
        })
    }

    fn write(&mut self, step: u64, scalars: &[(&str, f64)]) -> Result<()> {
        let Some(log) = self.events.as_mut() else {
            return Ok(());
        };
        let tagged: Vec<(String, f64)> = scalars
            .iter()
            .map(|(name, v)| (format!("{}/{name}", self.task), *v))
            .collect();
        log.scalars(step, now(), &tagged)?;
        Ok(())
    }

    /// Records a training episode; returns a collapse warning raised by it.
    pub fn train(&mut self, t: &TrainScalars) -> Result<Option<Warning>> {
        let raised = self.watch.train(t.episode, t.mean_loss);
        let mut scalars = vec![
            ("train/success", f64::from(u8::from(t.success))),
            ("train/return", t.ret),
            ("train/length", t.length as f64),
            ("train/exploration", t.exploration),
            ("train/loss", t.mean_loss),
            ("perf/steps_per_second", t.steps_per_second),
        ];
        let names: Vec<String> = t
            .diagnostics
            .iter()
            .map(|(n, _)| format!("learner/{n}"))
            .collect();
        for (name, (_, v)) in names.iter().zip(&t.diagnostics) {
            scalars.push((name, *v));
        }
        if t.episode.is_multiple_of(super::collapse::BLOCK) {
            if let Some(r) = self.watch.ratio {
                scalars.push(("collapse/loss_ratio", r));
                scalars.push((
                    "collapse/warning",
                    f64::from(u8::from(self.watch.warning.is_some())),
                ));
            }
        }
        self.write(t.episode, &scalars)?;
        Ok(raised)
    }

    /// Records an evaluation (success rate, mean return, mean length).
    pub fn eval(&mut self, episode: u64, success: f64, ret: f64, length: f64) -> Result<()> {
        self.watch.eval(success);
        self.write(
            episode,
            &[
                ("eval/success", success),
                ("eval/return", ret),
                ("eval/length", length),
            ],
        )
    }

    /// The event file's length (0 when off), recorded in checkpoints.
    pub fn len(&self) -> Result<u64> {
        Ok(match &self.events {
            Some(l) => {
                l.check_untouched()?;
                l.sync()?;
                l.len()?
            }
            None => 0,
        })
    }

    pub fn is_empty(&self) -> Result<bool> {
        Ok(self.len()? == 0)
    }
}
