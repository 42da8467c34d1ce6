//! The submission ledger in `<out>/slurm/`: the intents recorded before sbatch runs, the
//! accepted submissions, and their reconciliation with the jobs squeue shows by tag.

use super::squeue::jobs_by_tag;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The digest of a sweep file's bytes that a task checks before it maps its index to a run.
pub fn sweep_digest(bytes: &[u8]) -> String {
    format!("{:016x}", crate::store::codec::hash_bytes(bytes))
}

/// Files of the Slurm backend inside a sweep folder.
pub struct SlurmDir {
    pub root: PathBuf,
}

impl SlurmDir {
    pub fn new(out: &Path) -> Self {
        SlurmDir {
            root: out.join("slurm"),
        }
    }
    pub fn script(&self) -> PathBuf {
        self.root.join("array.sbatch")
    }
    pub fn logs(&self) -> PathBuf {
        self.root.join("logs")
    }
    pub fn submissions(&self) -> PathBuf {
        self.root.join("submissions.jsonl")
    }
    pub fn intents(&self) -> PathBuf {
        self.root.join("intents.jsonl")
    }
    /// The script of the array whose task 0 is grid index `offset`.
    pub fn script_at(&self, offset: usize) -> PathBuf {
        if offset == 0 {
            self.script()
        } else {
            self.root.join(format!("array_{offset}.sbatch"))
        }
    }
}

/// One accepted submission, a line of `submissions.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    pub job_id: String,
    /// Grid indices of the array's runs.
    pub indices: Vec<usize>,
    pub sweep_digest: String,
    /// Seconds since the Unix epoch.
    pub submitted: u64,
    /// The tag in the job's `--comment` (`panda-rl:<token>`); empty in older records.
    #[serde(default)]
    pub token: String,
    /// Grid index of array task 0: a grid larger than MaxArraySize is split into arrays.
    #[serde(default)]
    pub offset: usize,
}

impl Submission {
    /// (array job id, array task id) of grid index `i` in this submission.
    pub fn task_key(&self, i: usize) -> (String, usize) {
        (self.job_id.clone(), i - self.offset.min(i))
    }
}

/// A submission about to be made, recorded (and synced) before sbatch runs, so that a job
/// queued by an sbatch that then failed, or whose record could not be written, is found again
/// (through its `--comment`) instead of submitted twice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Intent {
    pub token: String,
    pub indices: Vec<usize>,
    pub offset: usize,
    pub sweep_digest: String,
    pub created: u64,
    /// Written by a later line of the same token once squeue showed no job with its tag.
    #[serde(default)]
    pub resolved: Option<String>,
}

/// The `--comment` an array is tagged with.
pub fn comment_tag(token: &str) -> String {
    format!("panda-rl:{token}")
}

/// The intents (the latest line per token, in order of first appearance).
pub fn read_intents(out: &Path) -> Result<Vec<Intent>> {
    let path = SlurmDir::new(out).intents();
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let mut v: Vec<Intent> = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        let it: Intent = serde_json::from_str(l).with_context(|| {
            format!(
                "{}: line {}: not a submission intent",
                path.display(),
                i + 1
            )
        })?;
        match v.iter_mut().find(|x| x.token == it.token) {
            Some(x) => *x = it,
            None => v.push(it),
        }
    }
    Ok(v)
}

pub(super) fn append_line(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    let mut line = serde_json::to_string(value)?;
    line.push('\n');
    f.write_all(line.as_bytes())
        .and_then(|()| f.sync_all())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Records the jobs of intents that have none yet, found in squeue by their tag; an intent
/// whose tag squeue does not show is closed (its sbatch queued nothing, or its job ended).
/// Returns a warning per job found this way, or why intents stay open.
pub fn reconcile(out: &Path, subs: &mut Vec<Submission>) -> Result<Vec<String>> {
    let open: Vec<Intent> = read_intents(out)?
        .into_iter()
        .filter(|i| i.resolved.is_none() && !subs.iter().any(|s| s.token == i.token))
        .collect();
    if open.is_empty() {
        return Ok(Vec::new());
    }
    let tags = match jobs_by_tag() {
        Ok(t) => t,
        Err(e) => {
            return Ok(vec![format!(
                "cannot tell whether {} earlier submission(s) were queued ({e:#}); \
                 their jobs, if any, are not shown",
                open.len()
            )])
        }
    };
    let mut warnings = Vec::new();
    for i in open {
        match tags.get(&i.token) {
            Some(job) => {
                let s = Submission {
                    job_id: job.clone(),
                    indices: i.indices.clone(),
                    sweep_digest: i.sweep_digest.clone(),
                    submitted: i.created,
                    token: i.token.clone(),
                    offset: i.offset,
                };
                record_submission(out, &s)?;
                warnings.push(format!(
                    "array job {job} (comment {}) was queued by an earlier submission that did not \
                     record it; recorded it now",
                    comment_tag(&i.token)
                ));
                subs.push(s);
            }
            None => append_line(
                &SlurmDir::new(out).intents(),
                &Intent {
                    resolved: Some("squeue shows no job with its tag".into()),
                    ..i
                },
            )?,
        }
    }
    Ok(warnings)
}

pub fn read_submissions(out: &Path) -> Result<Vec<Submission>> {
    let path = SlurmDir::new(out).submissions();
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).with_context(|| {
                format!(
                    "{}: line {}: not a submission record",
                    path.display(),
                    i + 1
                )
            })
        })
        .collect()
}

pub(super) fn record_submission(out: &Path, s: &Submission) -> Result<()> {
    append_line(&SlurmDir::new(out).submissions(), s)
}

/// The latest submission of each grid index: index -> (array job id, array task id).
pub(super) fn latest_jobs(subs: &[Submission]) -> BTreeMap<usize, (String, usize)> {
    let mut m = BTreeMap::new();
    for s in subs {
        for &i in &s.indices {
            m.insert(i, s.task_key(i));
        }
    }
    m
}

pub(super) fn unique_jobs(subs: &[Submission]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for s in subs {
        if !v.contains(&s.job_id) {
            v.push(s.job_id.clone());
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latest_submission_wins_per_index() {
        let sub = |job: &str, indices: Vec<usize>| Submission {
            job_id: job.into(),
            indices,
            sweep_digest: "d".into(),
            submitted: 0,
            token: String::new(),
            offset: 0,
        };
        let subs = vec![sub("5", vec![0, 1, 2]), sub("9", vec![2])];
        let m = latest_jobs(&subs);
        assert_eq!(m[&0], ("5".to_string(), 0));
        assert_eq!(m[&2], ("9".to_string(), 2));
        assert_eq!(unique_jobs(&subs), vec!["5".to_string(), "9".to_string()]);
    }
}
