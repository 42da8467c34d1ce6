//! What the scheduler says: squeue's lines parsed into task views, jobs found by their tag.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

/// A program on PATH, or an error naming it and what it is for.
pub(super) fn find_program(name: &str, purpose: &str) -> Result<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        let p = dir.join(name);
        if std::fs::metadata(&p).is_ok_and(|m| m.is_file()) {
            return Ok(p);
        }
    }
    bail!(
        "{name} not found on PATH ({}): {purpose}",
        std::env::var("PATH").unwrap_or_default()
    )
}

/// Array job ids by the `panda-rl:` tag in their comment, from `squeue --me`.
pub(super) fn jobs_by_tag() -> Result<BTreeMap<String, String>> {
    let squeue = find_program("squeue", "cannot look up the sweep's jobs")?;
    let out = Command::new(&squeue)
        .args(["-h", "--me", "-t", "all", "-o", "%F|%k"])
        .stdin(std::process::Stdio::null())
        .output()
        .with_context(|| format!("cannot run {}", squeue.display()))?;
    if !out.status.success() {
        bail!(
            "squeue failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let mut m = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        if let Some((job, comment)) = line.trim().split_once('|') {
            if let Some(token) = comment.strip_prefix("panda-rl:") {
                m.insert(token.to_string(), job.to_string());
            }
        }
    }
    Ok(m)
}

/// One array task as `squeue` sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskView {
    pub state: String,
    pub reason: String,
}

impl TaskView {
    /// Held: it will not run until someone releases it (`scontrol release`), and it must not
    /// be submitted again either.
    pub fn is_held(&self) -> bool {
        matches!(self.state.as_str(), "REQUEUE_HOLD" | "SPECIAL_EXIT")
            || (self.state == "PENDING"
                && matches!(self.reason.as_str(), "JobHeldAdmin" | "JobHeldUser"))
    }

    /// Queued, running or on its way out; a task in a final state (or gone) is not. A held
    /// task counts as queued.
    pub fn is_active(&self) -> bool {
        !matches!(
            self.state.as_str(),
            "COMPLETED"
                | "FAILED"
                | "CANCELLED"
                | "TIMEOUT"
                | "NODE_FAIL"
                | "PREEMPTED"
                | "OUT_OF_MEMORY"
                | "BOOT_FAIL"
                | "DEADLINE"
                | "REVOKED"
        )
    }

    pub fn describe(&self) -> String {
        if self.is_held() {
            return if self.state == "PENDING" {
                format!("HELD ({})", self.reason)
            } else {
                format!("HELD ({})", self.state)
            };
        }
        if self.reason.is_empty() || self.reason == "None" || self.state != "PENDING" {
            self.state.clone()
        } else {
            format!("{} ({})", self.state, self.reason)
        }
    }
}

/// The scheduler's view of array tasks: (array job id, array index) -> task.
pub type SchedulerView = BTreeMap<(String, usize), TaskView>;

/// Parses `squeue -h -r -o '%F|%K|%T|%r'` output; lines of non-array jobs are skipped.
pub fn parse_squeue(text: &str) -> SchedulerView {
    let mut view = SchedulerView::new();
    for line in text.lines() {
        let f: Vec<&str> = line.trim().split('|').collect();
        if let [job, index, state, reason] = f.as_slice() {
            if let Ok(i) = index.parse::<usize>() {
                view.insert(
                    (job.to_string(), i),
                    TaskView {
                        state: state.to_string(),
                        reason: reason.to_string(),
                    },
                );
            }
        }
    }
    view
}

/// Asks `squeue` (all states, one line per array task) about these array jobs. Jobs the
/// controller has forgotten are simply absent.
pub fn query_scheduler(job_ids: &[String]) -> Result<SchedulerView> {
    if job_ids.is_empty() {
        return Ok(SchedulerView::new());
    }
    let squeue = find_program("squeue", "cannot ask Slurm about the sweep's jobs")?;
    let out = Command::new(&squeue)
        .args(["-h", "-r", "-t", "all", "-o", "%F|%K|%T|%r", "-j"])
        .arg(job_ids.join(","))
        .output()
        .with_context(|| format!("cannot run {}", squeue.display()))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        // A single job id the controller no longer knows is an error to squeue.
        if stderr.contains("Invalid job id") {
            return Ok(SchedulerView::new());
        }
        let lines: Vec<&str> = stderr
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        bail!("squeue failed ({}): {}", out.status, lines.join("; "));
    }
    Ok(parse_squeue(&String::from_utf8_lossy(&out.stdout)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_become_task_views() {
        let v = parse_squeue(
            "12|0|RUNNING|None\n12|3|PENDING|BeginTime\n13|N/A|RUNNING|None\n12|4|COMPLETED|None\n",
        );
        assert_eq!(v.len(), 3);
        let t = &v[&("12".to_string(), 3)];
        assert!(t.is_active());
        assert_eq!(t.describe(), "PENDING (BeginTime)");
        assert!(!v[&("12".to_string(), 4)].is_active());
        assert_eq!(v[&("12".to_string(), 0)].describe(), "RUNNING");
    }
}
