//! Submitting a sweep: the unfinished runs split into arrays below MaxArraySize, their
//! scripts written, each array recorded as an intent and handed to sbatch.

use super::ledger::{
    append_line, comment_tag, read_submissions, reconcile, record_submission, sweep_digest,
    unique_jobs, Intent, SlurmDir, Submission,
};
use super::options::SlurmOptions;
use super::script::{array_spec, check_sbatch_path, render_script, ScriptPlan};
use super::squeue::{find_program, jobs_by_tag, query_scheduler};
use crate::experiment::sweep::Sweep;
use anyhow::{bail, Context, Result};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Slurm's default MaxArraySize (array task ids are below it).
pub const DEFAULT_MAX_ARRAY_SIZE: usize = 1001;

/// The cluster's MaxArraySize: `PANDA_RL_MAX_ARRAY_SIZE`, else `scontrol show config`, else
/// Slurm's default.
pub fn max_array_size() -> usize {
    if let Some(n) = std::env::var("PANDA_RL_MAX_ARRAY_SIZE")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|n| *n > 0)
    {
        return n;
    }
    Command::new("scontrol")
        .args(["show", "config"])
        .stdin(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| parse_max_array_size(&String::from_utf8_lossy(&o.stdout)))
        .unwrap_or(DEFAULT_MAX_ARRAY_SIZE)
}

/// `MaxArraySize = N` from `scontrol show config` output.
pub fn parse_max_array_size(config: &str) -> Option<usize> {
    config.lines().find_map(|l| {
        let (k, v) = l.split_once('=')?;
        (k.trim() == "MaxArraySize")
            .then(|| v.trim().parse().ok())
            .flatten()
            .filter(|n: &usize| *n > 0)
    })
}

/// Splits grid indices into arrays whose task ids (index - offset) stay below `max`:
/// (offset, grid indices) per array. Offsets are multiples of `max`, so below it the array
/// task id is the grid index.
pub fn split_arrays(indices: &[usize], max: usize) -> Vec<(usize, Vec<usize>)> {
    let sorted: BTreeSet<usize> = indices.iter().copied().collect();
    let mut out: Vec<(usize, Vec<usize>)> = Vec::new();
    for i in sorted {
        let offset = i - i % max.max(1);
        match out.last_mut() {
            Some((o, v)) if *o == offset => v.push(i),
            _ => out.push((offset, vec![i])),
        }
    }
    out
}

/// What [`submit`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum SubmitOutcome {
    /// Every run is finished or has a queued or running task: nothing submitted.
    NothingToDo,
    /// `--emit-only`: the scripts are written, not submitted.
    Emitted { scripts: Vec<PathBuf> },
    /// (array job id, script) per array.
    Submitted { jobs: Vec<(String, PathBuf)> },
}

#[derive(Debug, Clone, PartialEq)]
pub struct SubmitReport {
    pub outcome: SubmitOutcome,
    /// Grid indices submitted (or emitted).
    pub indices: Vec<usize>,
    /// How many arrays they were split into (MaxArraySize).
    pub arrays: usize,
    pub finished: usize,
    /// Unfinished runs left out because an earlier task of theirs is still queued, running or
    /// held.
    pub queued: Vec<usize>,
    pub warnings: Vec<String>,
}

impl SubmitReport {
    /// What `runner sweep --backend slurm` prints.
    pub fn describe(&self, sweep: &Sweep) -> String {
        let mut s = String::new();
        for w in &self.warnings {
            s.push_str(&format!("warning: {w}\n"));
        }
        let total = sweep.runs.len();
        s.push_str(&format!(
            "sweep {}: {total} runs, {} finished, {} queued or running, {} in this array",
            sweep.spec.name,
            self.finished,
            self.queued.len(),
            self.indices.len()
        ));
        if self.arrays > 1 {
            s.push_str(&format!(
                " (grid indices {}, split into {} arrays below the cluster's MaxArraySize)",
                array_spec(&self.indices, None),
                self.arrays
            ));
        } else if !self.indices.is_empty() {
            s.push_str(&format!(" (--array={})", array_spec(&self.indices, None)));
        }
        s.push('\n');
        match &self.outcome {
            SubmitOutcome::NothingToDo => s.push_str("nothing to submit\n"),
            SubmitOutcome::Emitted { scripts } => {
                for script in scripts {
                    s.push_str(&format!(
                        "wrote {} (not submitted: `sbatch {}` submits it, unrecorded, so \
                         `runner sweep status` will not show its tasks)\n",
                        script.display(),
                        script.display()
                    ));
                }
            }
            SubmitOutcome::Submitted { jobs } => {
                for (job_id, script) in jobs {
                    s.push_str(&format!(
                        "submitted array job {job_id} ({})\n",
                        script.display()
                    ));
                }
                s.push_str(&format!(
                    "logs: {}\nstatus: runner sweep status {}\n",
                    SlurmDir::new(&sweep.out).logs().display(),
                    sweep.out.display()
                ));
            }
        }
        s
    }
}

fn unix_seconds() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// A token no other submission uses: the sweep digest's head, the time and the pid.
fn new_token(digest: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!(
        "{}-{nanos:x}-{}",
        &digest[..digest.len().min(8)],
        std::process::id()
    )
}

/// Writes the array scripts for the sweep's unfinished runs and submits them with sbatch
/// (unless `emit_only`). Run folders are checked (`Sweep::check_existing`) by the caller.
/// Nothing is written when sbatch is missing. Each array is recorded as an intent before
/// sbatch runs and tagged `--comment=panda-rl:<token>`; earlier intents without a recorded job
/// are first looked up in squeue by that tag, so a job is never submitted twice because an
/// sbatch timed out after queueing it or its record could not be written.
pub fn submit(sweep: &Sweep, opts: &SlurmOptions, emit_only: bool) -> Result<SubmitReport> {
    opts.validate()?;
    let sbatch = if emit_only {
        None
    } else {
        Some(find_program(
            "sbatch",
            "the Slurm backend submits with sbatch; run this on a machine that can submit jobs, \
             or pass --emit-only to only write the script",
        )?)
    };
    let out = std::path::absolute(&sweep.out)
        .with_context(|| format!("cannot resolve {}", sweep.out.display()))?;
    check_sbatch_path(&out)?;
    let digest = sweep_digest(sweep.text.as_bytes());
    let mut subs = read_submissions(&out)?;
    let mut warnings = if emit_only {
        Vec::new()
    } else {
        reconcile(&out, &mut subs)?
    };
    let active = active_runs(sweep, &subs, &out, &digest, &mut warnings)?;
    let mut indices = Vec::new();
    let mut queued = Vec::new();
    let mut finished = 0;
    for r in &sweep.runs {
        if Sweep::is_finished(r) {
            finished += 1;
        } else if active.contains(&r.index) {
            queued.push(r.index);
        } else {
            indices.push(r.index);
        }
    }
    let arrays = split_arrays(&indices, max_array_size());
    let report = |outcome, warnings: &Vec<String>| SubmitReport {
        outcome,
        indices: indices.clone(),
        arrays: arrays.len(),
        finished,
        queued: queued.clone(),
        warnings: warnings.clone(),
    };
    if indices.is_empty() {
        return Ok(report(SubmitOutcome::NothingToDo, &warnings));
    }

    sweep.materialise()?;
    let sd = SlurmDir::new(&out);
    std::fs::create_dir_all(sd.logs())
        .with_context(|| format!("cannot create {}", sd.logs().display()))?;
    let scripts = write_scripts(sweep, opts, &out, &sd, &arrays, &digest)?;
    let Some(sbatch) = sbatch else {
        return Ok(report(SubmitOutcome::Emitted { scripts }, &warnings));
    };
    let plan = Arrays {
        out: &out,
        sd: &sd,
        arrays: &arrays,
        scripts: &scripts,
        digest: &digest,
    };
    let jobs = plan.submit(&sbatch, &mut warnings)?;
    Ok(report(SubmitOutcome::Submitted { jobs }, &warnings))
}

/// The runs whose earlier tasks are still queued, running or held: they keep them. The sweep
/// file must not change under them, since they map their index to a run through it.
fn active_runs(
    sweep: &Sweep,
    subs: &[Submission],
    out: &Path,
    digest: &str,
    warnings: &mut Vec<String>,
) -> Result<BTreeSet<usize>> {
    let mut active: BTreeSet<usize> = BTreeSet::new();
    if !subs.is_empty() {
        match query_scheduler(&unique_jobs(subs)) {
            Ok(view) => {
                for s in subs {
                    let mut live = Vec::new();
                    for &i in &s.indices {
                        let key = s.task_key(i);
                        let Some(t) = view.get(&key).filter(|t| t.is_active()) else {
                            continue;
                        };
                        if t.is_held() {
                            warnings.push(format!(
                                "run {i}: task {}_{} is {}; it is not submitted again: \
                                 `scontrol release {}_{}` lets it run",
                                key.0,
                                key.1,
                                t.describe(),
                                key.0,
                                key.1
                            ));
                        }
                        live.push(i);
                    }
                    if !live.is_empty() && s.sweep_digest != digest {
                        bail!(
                            "array job {} of this sweep still has tasks queued or running ({}) that \
                             read {}, and {} differs from it now; wait for them or `scancel {}`, then submit again",
                            s.job_id,
                            array_spec(&live, None),
                            out.join("sweep.yaml").display(),
                            sweep.source.display(),
                            s.job_id
                        );
                    }
                    active.extend(live);
                }
            }
            Err(e) => warnings.push(format!(
                "cannot ask the scheduler which earlier tasks are still queued ({e:#}); \
                 submitting every unfinished run (a duplicate task finds its run locked or finished and exits)"
            )),
        }
    }
    Ok(active)
}

/// Writes one array script per part of the grid; returns their paths.
fn write_scripts(
    sweep: &Sweep,
    opts: &SlurmOptions,
    out: &Path,
    sd: &SlurmDir,
    arrays: &[(usize, Vec<usize>)],
    digest: &str,
) -> Result<Vec<PathBuf>> {
    let mut scripts = Vec::new();
    for (offset, part) in arrays {
        let script = render_script(&ScriptPlan {
            sweep_name: &sweep.spec.name,
            out,
            indices: part,
            offset: *offset,
            digest,
            opts,
        });
        let path = sd.script_at(*offset);
        crate::store::files::write_atomic(&path, script.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
        scripts.push(path);
    }
    Ok(scripts)
}

/// The array scripts written for one submission.
struct Arrays<'a> {
    out: &'a Path,
    sd: &'a SlurmDir,
    arrays: &'a [(usize, Vec<usize>)],
    scripts: &'a [PathBuf],
    digest: &'a str,
}

impl Arrays<'_> {
    /// Records an intent, runs sbatch and records the job, array by array; returns the jobs.
    fn submit(&self, sbatch: &Path, warnings: &mut Vec<String>) -> Result<Vec<(String, PathBuf)>> {
        let (out, sd, digest) = (self.out, self.sd, self.digest);
        let mut jobs = Vec::new();
        for ((offset, part), script) in self.arrays.iter().zip(self.scripts) {
            let intent = Intent {
                token: new_token(digest),
                indices: part.clone(),
                offset: *offset,
                sweep_digest: digest.to_string(),
                created: unix_seconds(),
                resolved: None,
            };
            append_line(&sd.intents(), &intent).context("nothing was submitted")?;
            let job_id = sbatch_one(sbatch, script, out, &intent, warnings).map_err(|e| {
                if jobs.is_empty() {
                    e
                } else {
                    e.context(format!(
                        "array job(s) {} of this sweep were submitted and recorded before this one",
                        jobs.iter()
                            .map(|(j, _): &(String, PathBuf)| j.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                }
            })?;
            let record = Submission {
                job_id: job_id.clone(),
                indices: part.clone(),
                sweep_digest: digest.to_string(),
                submitted: unix_seconds(),
                token: intent.token.clone(),
                offset: *offset,
            };
            if let Err(e) = record_submission(out, &record) {
                println!("submitted array job {job_id} ({})", script.display());
                bail!(
                    "sbatch queued array job {job_id}, but recording it in {} failed: {e:#}\n\
                     the job runs; `scancel {job_id}` cancels it. Left alone, the next \
                     `runner sweep --backend slurm` finds it by its comment {} and records it \
                     instead of submitting its runs again",
                    sd.submissions().display(),
                    comment_tag(&intent.token)
                );
            }
            jobs.push((job_id, script.clone()));
        }
        Ok(jobs)
    }
}

/// Runs sbatch for one array tagged with the intent's token; returns its job id. When sbatch
/// fails, squeue is asked for the tag: a job it queued anyway (a timeout after queueing) is
/// taken, and otherwise the error says that nothing was submitted.
fn sbatch_one(
    sbatch: &Path,
    script: &Path,
    out: &Path,
    intent: &Intent,
    warnings: &mut Vec<String>,
) -> Result<String> {
    let tag = comment_tag(&intent.token);
    let res = Command::new(sbatch)
        .arg("--parsable")
        .arg(format!("--comment={tag}"))
        .arg(script)
        .current_dir(out)
        .stdin(std::process::Stdio::null())
        .output()
        .with_context(|| format!("cannot run {}", sbatch.display()))?;
    let stdout = String::from_utf8_lossy(&res.stdout);
    let stderr = String::from_utf8_lossy(&res.stderr);
    if !res.status.success() {
        return match jobs_by_tag() {
            Ok(tags) => match tags.get(&intent.token) {
                Some(job) => {
                    warnings.push(format!(
                        "sbatch failed ({}: {}) but queued array job {job} (comment {tag}) anyway; \
                         recorded it",
                        res.status,
                        stderr.trim()
                    ));
                    Ok(job.clone())
                }
                None => bail!(
                    "sbatch rejected {} ({}): {}\nsqueue shows no job with comment {tag}: nothing \
                     was submitted and no run has trained (new run folders hold only their run.yaml); \
                     fix the options and run the same command again",
                    script.display(),
                    res.status,
                    stderr.trim()
                ),
            },
            Err(e) => bail!(
                "sbatch failed for {} ({}): {}\ncannot tell whether it queued the array anyway \
                 ({e:#}); `squeue --me -o '%F %k'` shows a job with comment {tag} if it did. \
                 Running the same command again looks for it first and does not submit it twice",
                script.display(),
                res.status,
                stderr.trim()
            ),
        };
    }
    // `--parsable` prints "<job id>" or "<job id>;<cluster>".
    let job_id = stdout
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    if job_id.is_empty() || !job_id.chars().all(|c| c.is_ascii_digit()) {
        bail!(
            "sbatch accepted {} but printed no job id (stdout: '{}', stderr: '{}'); \
             the next `runner sweep --backend slurm` looks for its comment {tag} in squeue",
            script.display(),
            stdout.trim(),
            stderr.trim()
        );
    }
    Ok(job_id)
}

#[cfg(test)]
mod tests {
    use super::super::ledger::latest_jobs;
    use super::*;

    fn opts() -> SlurmOptions {
        SlurmOptions::new(PathBuf::from("/opt/panda rl/runner"))
    }

    #[test]
    fn grids_beyond_max_array_size_are_split_with_offsets() {
        assert_eq!(
            split_arrays(&[0, 1, 2, 3], 1001),
            vec![(0, vec![0, 1, 2, 3])]
        );
        assert_eq!(
            split_arrays(&[5, 0, 1, 2, 3, 4, 9], 3),
            vec![(0, vec![0, 1, 2]), (3, vec![3, 4, 5]), (9, vec![9])]
        );
        assert_eq!(
            split_arrays(&[1500, 2], 1001),
            vec![(0, vec![2]), (1001, vec![1500])]
        );
        let cfg = "Configuration data as of 2026-01-01T00:00:00\nMaxArraySize            = 1001\nMaxJobCount = 10000\n";
        assert_eq!(parse_max_array_size(cfg), Some(1001));
        assert_eq!(parse_max_array_size("MaxJobCount = 3\n"), None);
        let s = render_script(&ScriptPlan {
            sweep_name: "s",
            out: Path::new("/data/s"),
            indices: &[1001, 1002, 1005],
            offset: 1001,
            digest: "00ff00ff00ff00ff",
            opts: &opts(),
        });
        assert!(s.contains("#SBATCH --array=0-1,4\n"), "{s}");
        assert!(
            s.contains("--index \"$((SLURM_ARRAY_TASK_ID + 1001))\" --digest"),
            "{s}"
        );
        let sub = Submission {
            job_id: "7".into(),
            indices: vec![1001, 1005],
            sweep_digest: "d".into(),
            submitted: 0,
            token: "t".into(),
            offset: 1001,
        };
        assert_eq!(latest_jobs(&[sub])[&1005], ("7".to_string(), 4));
    }
}
