//! The run-folder lock, `train.lock`, made to hold on shared filesystems (NFS, Lustre).
//!
//! `flock` is node-local on Lustre with `localflock` and on NFS mounted `nolock`/`local_lock`,
//! so the lock is a file instead: each process writes its own `train.lock.<host>.<pid>.new`
//! and hard-links it to `train.lock` (atomic on every POSIX filesystem, NFSv2 included; a lost
//! reply is caught by the link count). The file records host, boot id, pid, process start
//! time, Slurm job and a heartbeat (Unix seconds) that a thread of the holder rewrites in place
//! every [`Timing::heartbeat`]. The holder checks before each write that `train.lock` is still
//! its own inode, and a resumer cuts the logs back into new files, so that a holder frozen
//! between its check and its write (SIGSTOP, a suspended VM) appends only to files nobody
//! reads any more. Another process breaks the lock only when the holder is provably gone: its
//! pid no longer runs on the same host and boot, its Slurm job is no longer running (asked
//! from a task of the same cluster), or its
//! heartbeat is older than [`Timing::stale`] (`PANDA_RL_LOCK_STALE_SECONDS`, default 600).
//!
//! Taking the lock also checks that the filesystem has what this needs ([`fs_caps`]): rename
//! over an existing file, hard links, and one device and inode number with a link count of 2
//! for the two names of the linked file. A filesystem without them (sshfs, some FUSE and
//! cluster filesystems) fails the run before anything is written, naming the call that failed.

use super::fs_caps;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::os::unix::fs::{FileExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

/// Default seconds without a heartbeat after which a holder counts as gone.
pub const DEFAULT_STALE_SECONDS: f64 = 600.0;

/// Exit code of a process that found its run held by another, or lost the lock to one.
pub const BUSY_EXIT_CODE: u8 = 4;

/// How often the holder beats and how old a heartbeat may get.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    pub stale: Duration,
    pub heartbeat: Duration,
}

impl Timing {
    /// From `PANDA_RL_LOCK_STALE_SECONDS` (default 600 s); the heartbeat is a tenth of it.
    pub fn from_env() -> Timing {
        let stale = std::env::var("PANDA_RL_LOCK_STALE_SECONDS")
            .ok()
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s > 0.0)
            .unwrap_or(DEFAULT_STALE_SECONDS);
        Timing {
            stale: Duration::from_secs_f64(stale),
            heartbeat: Duration::from_secs_f64(stale / 10.0),
        }
    }
}

/// What `train.lock` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LockInfo {
    pub host: String,
    pub boot_id: String,
    pub pid: u32,
    /// The process's start time in clock ticks since boot (`/proc/<pid>/stat`), against pid reuse.
    pub start_ticks: Option<u64>,
    /// `SLURM_JOB_ID`, and the array task as `<array job>_<index>`.
    pub slurm_job: Option<String>,
    pub slurm_task: Option<String>,
    pub slurm_restart: Option<u64>,
    /// `SLURM_CLUSTER_NAME`: squeue is asked about the job only from the same cluster.
    #[serde(default)]
    pub slurm_cluster: Option<String>,
    /// Unique per acquisition.
    pub token: String,
    /// Unix seconds of the last heartbeat, by the holder's clock.
    pub heartbeat: u64,
    /// The stale timeout the holder runs with (seconds).
    pub stale_seconds: f64,
    /// Set (never written) for a file that is not a lock of this format: why.
    #[serde(skip)]
    pub unreadable: Option<String>,
}

impl LockInfo {
    /// "slurm task 12_3 (job 15), pid 7 on node1" or "pid 7 on node1".
    pub fn describe(&self) -> String {
        if let Some(why) = &self.unreadable {
            return format!("an unknown process (train.lock is not a lock of this runner: {why})");
        }
        let who = format!("pid {} on {}", self.pid, self.host);
        match (&self.slurm_task, &self.slurm_job) {
            (Some(t), Some(j)) => format!("slurm task {t} (job {j}), {who}"),
            (None, Some(j)) => format!("slurm job {j}, {who}"),
            _ => who,
        }
    }

    /// Seconds since the heartbeat, by this machine's clock (0 if it lies in the future).
    pub fn age(&self) -> u64 {
        unix_now().saturating_sub(self.heartbeat)
    }

    /// A lock file of an unknown format, judged by its modification time only.
    fn is_unreadable(&self) -> bool {
        self.unreadable.is_some()
    }
}

/// Another process is training this run folder (it holds `train.lock`).
#[derive(Debug, thiserror::Error)]
#[error("{dir} is being trained by {holder} (it holds {dir}/train.lock)")]
pub struct RunBusy {
    pub dir: String,
    pub holder: String,
}

/// This process no longer holds the run folder's lock: another broke it (this one looked gone).
#[derive(Debug, thiserror::Error)]
#[error(
    "lost the lock of {dir}: train.lock {now}; stopping without writing anything more \
     (the other process's checkpoint and logs stand)"
)]
pub struct LockLost {
    pub dir: String,
    pub now: String,
}

/// True if `e` says the run is held by another process or this one lost it.
pub fn is_busy(e: &anyhow::Error) -> bool {
    e.downcast_ref::<RunBusy>().is_some() || e.downcast_ref::<LockLost>().is_some()
}

pub fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "?".into())
}

fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|h| h.trim().to_string())
        .unwrap_or_default()
}

/// Field 22 of `/proc/<pid>/stat`: start time in clock ticks since boot; None if not running.
/// A zombie (state Z or X: killed, not yet reaped) does not run: a killed run's orphan stays
/// one until the container's init reaps it, which some inits never do.
fn start_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let mut fields = stat.rsplit_once(')')?.1.split_whitespace();
    if matches!(fields.next()?, "Z" | "X" | "x") {
        return None;
    }
    fields.nth(18)?.parse().ok()
}

fn env_var(k: &str) -> Option<String> {
    std::env::var(k).ok().filter(|v| !v.is_empty())
}

/// This process as a lock holder.
pub fn me(timing: Timing) -> LockInfo {
    let pid = std::process::id();
    let slurm_task = match (
        env_var("SLURM_ARRAY_JOB_ID"),
        env_var("SLURM_ARRAY_TASK_ID"),
    ) {
        (Some(a), Some(i)) => Some(format!("{a}_{i}")),
        _ => None,
    };
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let host = hostname();
    LockInfo {
        token: format!("{host}-{pid}-{nanos}"),
        host,
        boot_id: boot_id(),
        pid,
        start_ticks: start_ticks(pid),
        slurm_job: env_var("SLURM_JOB_ID"),
        slurm_task,
        slurm_restart: env_var("SLURM_RESTART_COUNT").and_then(|v| v.parse().ok()),
        slurm_cluster: env_var("SLURM_CLUSTER_NAME"),
        heartbeat: unix_now(),
        stale_seconds: timing.stale.as_secs_f64(),
        unreadable: None,
    }
}

/// A suffix that no other process uses for its temporary files: `<host>.<pid>`.
pub fn process_suffix() -> String {
    format!("{}.{}", hostname(), std::process::id())
}

/// Reads `train.lock`: Ok(None) if there is none. An unparsable file (a write caught half
/// way) is read again up to `retries` times before it is an error.
pub fn read(path: &Path, retries: u32) -> Result<Option<LockInfo>> {
    let mut last = String::new();
    for attempt in 0..=retries {
        if attempt > 0 {
            std::thread::sleep(Duration::from_millis(20 << attempt));
        }
        match std::fs::read(path) {
            Ok(bytes) => match serde_json::from_slice::<LockInfo>(&bytes) {
                Ok(info) => return Ok(Some(info)),
                Err(e) => last = e.to_string(),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
        }
    }
    anyhow::bail!("{} is not a lock file ({last})", path.display())
}

/// Slurm states in which a job's processes may still run.
const LIVE_STATES: &[&str] = &[
    "RUNNING",
    "COMPLETING",
    "CONFIGURING",
    "SUSPENDED",
    "STOPPED",
    "SIGNALING",
    "RESIZING",
    "STAGE_OUT",
];

/// The Slurm job's state: Some(true) if it may still run, Some(false) if it provably does not,
/// None if squeue cannot tell.
fn slurm_job_live(job: &str) -> Option<bool> {
    let out = std::process::Command::new("squeue")
        .args(["-h", "-t", "all", "-o", "%T", "-j", job])
        .stdin(std::process::Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return String::from_utf8_lossy(&out.stderr)
            .contains("Invalid job id")
            .then_some(false);
    }
    let text = String::from_utf8_lossy(&out.stdout);
    Some(
        text.lines()
            .any(|l| LIVE_STATES.contains(&l.trim().to_uppercase().as_str())),
    )
}

/// Why the holder is provably gone, or None if it may still be working.
pub fn gone(info: &LockInfo, timing: Timing) -> Option<String> {
    let here = me(timing);
    if info.is_unreadable() {
        let age = info.age();
        return (age as f64 > timing.stale.as_secs_f64()).then(|| {
            format!(
                "it was last changed {age} s ago, past the {:.0} s timeout",
                timing.stale.as_secs_f64()
            )
        });
    }
    if info.host == here.host && !info.boot_id.is_empty() && info.boot_id == here.boot_id {
        let running = start_ticks(info.pid);
        if running.is_none() || (info.start_ticks.is_some() && running != info.start_ticks) {
            return Some(format!("pid {} no longer runs on {}", info.pid, info.host));
        }
    } else if info.host == here.host && info.boot_id != here.boot_id {
        return Some(format!("{} rebooted since", info.host));
    }
    if let Some(job) = &info.slurm_job {
        if here.slurm_job.as_ref() == Some(job) && here.slurm_restart > info.slurm_restart {
            return Some(format!("it was an earlier run of this Slurm job {job}"));
        }
        // An unknown job id proves the job finished only to its own cluster's controller.
        let same_cluster = here.slurm_job.is_some() && here.slurm_cluster == info.slurm_cluster;
        if same_cluster && slurm_job_live(job) == Some(false) {
            return Some(format!("its Slurm job {job} is no longer running"));
        }
    }
    let age = info.age();
    if age as f64 > timing.stale.as_secs_f64() {
        return Some(format!(
            "its heartbeat is {age} s old, past the {:.0} s timeout",
            timing.stale.as_secs_f64()
        ));
    }
    None
}

/// A held `train.lock`; released (removed, if still ours) on drop.
pub struct RunLock {
    path: PathBuf,
    dir: String,
    file: std::sync::Arc<File>,
    stop: Option<mpsc::Sender<()>>,
    beat: Option<std::thread::JoinHandle<()>>,
}

fn same_file(a: &std::fs::Metadata, b: &std::fs::Metadata) -> bool {
    a.dev() == b.dev() && a.ino() == b.ino()
}

fn encode(info: &LockInfo) -> Vec<u8> {
    let mut v = serde_json::to_vec(info).expect("serialisable");
    v.push(b'\n');
    v
}

/// Who holds `lock` now; None when nobody does any more. A file not of this format (an older
/// runner's `flock` file, or garbage) is held by an unknown holder whose heartbeat is its age.
fn current_holder(lock: &Path, timing: Timing) -> Result<Option<LockInfo>> {
    let e = match read(lock, 3) {
        Ok(held) => return Ok(held),
        Err(e) => e,
    };
    match std::fs::metadata(lock).and_then(|m| m.modified()) {
        Ok(t) => Ok(Some(LockInfo {
            host: "?".into(),
            boot_id: String::new(),
            pid: 0,
            start_ticks: None,
            slurm_job: None,
            slurm_task: None,
            slurm_restart: None,
            slurm_cluster: None,
            token: String::new(),
            heartbeat: t
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            stale_seconds: timing.stale.as_secs_f64(),
            unreadable: Some(format!("{e:#}")),
        })),
        Err(m) if m.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(m) => Err(m).with_context(|| format!("cannot stat {}", lock.display())),
    }
}

/// Breaks the lock `held`, judged gone for `why`: moves it aside (only one breaker wins the
/// rename), and puts it back if what was moved is not the lock judged gone.
fn break_lock(dir: &Path, lock: &Path, held: &LockInfo, why: &str) -> Result<()> {
    let mut aside = lock.as_os_str().to_owned();
    aside.push(format!(".{}.broken", process_suffix()));
    let aside = PathBuf::from(aside);
    match std::fs::rename(lock, &aside) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("cannot break {}", lock.display())),
    }
    let moved = read(&aside, 3).ok().flatten();
    if held.unreadable.is_none() && moved.as_ref().map(|m| &m.token) != Some(&held.token) {
        let _ = std::fs::hard_link(&aside, lock);
    } else {
        eprintln!(
            "note: broke the lock of {} held by {}: {why}",
            dir.display(),
            held.describe()
        );
    }
    let _ = std::fs::remove_file(&aside);
    Ok(())
}

impl RunLock {
    /// Takes `lock` (the lock file of run folder `dir`), breaking it only if its holder is
    /// provably gone; [`RunBusy`] names the holder otherwise.
    pub fn acquire(dir: &Path, lock: &Path) -> Result<RunLock> {
        let timing = Timing::from_env();
        let shown = dir.display().to_string();
        let mut tmp = lock.as_os_str().to_owned();
        tmp.push(format!(".{}.new", process_suffix()));
        let tmp = PathBuf::from(tmp);
        let info = me(timing);
        let bytes = encode(&info);
        let cleanup = |e: anyhow::Error| {
            let _ = std::fs::remove_file(&tmp);
            e
        };
        // What the run needs from the filesystem besides the link, asked before anything is
        // written: rename over an existing file.
        let mut probe = lock.as_os_str().to_owned();
        probe.push(format!(".{}.probe", process_suffix()));
        fs_caps::check_rename(dir, Path::new(&probe), &tmp)?;
        for _ in 0..10 {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .truncate(true)
                .read(true)
                .write(true)
                .open(&tmp)
                .with_context(|| format!("cannot create {}", tmp.display()))?;
            file.write_all_at(&bytes, 0)
                .and_then(|()| file.sync_all())
                .with_context(|| format!("cannot write {}", tmp.display()))
                .map_err(cleanup)?;
            let linked = match std::fs::hard_link(&tmp, lock) {
                Ok(()) => true,
                // A link whose reply was lost still counts (NFS).
                Err(_) if file.metadata().is_ok_and(|m| m.nlink() == 2) => true,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => false,
                Err(e) => return Err(cleanup(fs_caps::link_failed(dir, &tmp, lock, &e))),
            };
            if linked {
                // A filesystem whose link is not one file (sshfs numbers each name apart) would
                // leave every later check failing: say so now, and take the new name back (it
                // is ours: the link made it).
                if let Err(e) = fs_caps::check_link(dir, &file, &tmp, lock) {
                    let _ = std::fs::remove_file(lock);
                    return Err(cleanup(e));
                }
                let _ = std::fs::remove_file(&tmp);
                return Ok(RunLock::start(lock, shown, file, info, timing));
            }
            let _ = std::fs::remove_file(&tmp);
            let Some(held) = current_holder(lock, timing)? else {
                continue; // released meanwhile
            };
            let Some(why) = gone(&held, timing) else {
                return Err(RunBusy {
                    dir: shown,
                    holder: format!("{}, heartbeat {} s ago", held.describe(), held.age()),
                }
                .into());
            };
            break_lock(dir, lock, &held, &why)?;
        }
        anyhow::bail!("cannot take {}: it keeps changing hands", lock.display())
    }

    fn start(lock: &Path, dir: String, file: File, info: LockInfo, timing: Timing) -> RunLock {
        let file = std::sync::Arc::new(file);
        let (tx, rx) = mpsc::channel::<()>();
        let beat_file = std::sync::Arc::clone(&file);
        let beat = std::thread::spawn(move || {
            let mut info = info;
            // Writes go to our own inode: a lock someone broke is never overwritten.
            while let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(timing.heartbeat) {
                info.heartbeat = unix_now();
                let bytes = encode(&info);
                let _ = beat_file
                    .write_all_at(&bytes, 0)
                    .and_then(|()| beat_file.set_len(bytes.len() as u64))
                    .and_then(|()| beat_file.sync_data());
            }
        });
        RunLock {
            path: lock.to_path_buf(),
            dir,
            file,
            stop: Some(tx),
            beat: Some(beat),
        }
    }

    /// Fails with [`LockLost`] unless `train.lock` is still this process's file.
    pub fn check(&self) -> Result<()> {
        let mine = self
            .file
            .metadata()
            .with_context(|| format!("cannot stat the lock {}", self.path.display()))?;
        // A breaker that moved our lock aside by mistake puts it back at once: look twice.
        let mut look = std::fs::metadata(&self.path);
        if !look.as_ref().is_ok_and(|m| same_file(&mine, m)) {
            std::thread::sleep(Duration::from_millis(100));
            look = std::fs::metadata(&self.path);
        }
        let now = match look {
            Ok(m) if same_file(&mine, &m) => return Ok(()),
            Ok(_) => match read(&self.path, 3) {
                Ok(Some(h)) => format!("is held by {}", h.describe()),
                _ => "belongs to another process".into(),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => "is gone".into(),
            Err(e) => {
                return Err(e).with_context(|| format!("cannot stat {}", self.path.display()))
            }
        };
        Err(LockLost {
            dir: self.dir.clone(),
            now,
        }
        .into())
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(b) = self.beat.take() {
            let _ = b.join();
        }
        if self.check().is_ok() {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}
