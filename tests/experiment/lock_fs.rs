//! The run-folder lock on a FUSE filesystem that lacks what it needs: sshfs, mounted here with
//! OpenSSH's sftp-server as its "ssh" (a script that starts the server on the pipe sshfs opens;
//! no sshd, no network). The server's `-P` denies the OpenSSH extensions that give sshfs hard
//! links (`hardlink`) and rename over an existing file (`posix-rename`), as an SFTP server
//! without them would; with both, sshfs makes links whose two names have their own inode
//! numbers. Each case must fail the run at once, naming the call, the path and the errno, and
//! leave the run folder as it was. Skipped (with a message) only where there is no /dev/fuse.

use crate::common;

use common::*;
use panda_rl::experiment::spec::RunSpec;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SFTP_SERVER: &str = "/usr/lib/openssh/sftp-server";

fn spec() -> &'static str {
    "task: point_reach\nalgorithm: random\nseed: 5\nepisodes: 6\nmax_steps: 20\n\
     eval: {every: 3, episodes: 1}\ncheckpoint_every: 3\nhyperparameters: {}\n"
}

/// False, with the reason on stderr (past the test harness's capture), where FUSE cannot be
/// mounted at all.
fn fuse_present() -> bool {
    if Path::new("/dev/fuse").exists() {
        return true;
    }
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED tests/experiment/lock_fs.rs: /dev/fuse does not exist, so no FUSE filesystem can be \
         mounted here"
    );
    false
}

/// Whether `/proc/self/mountinfo` has a fuse.sshfs mount at `at` (canonical, without spaces).
fn mounted(at: &Path) -> bool {
    let table = std::fs::read_to_string("/proc/self/mountinfo").unwrap();
    table.lines().any(|l| {
        l.split(' ').nth(4) == Some(at.to_str().unwrap())
            && l.split_once(" - ")
                .is_some_and(|(_, r)| r.starts_with("fuse.sshfs "))
    })
}

fn unmount(at: &Path) -> bool {
    let quiet = |c: &mut Command| c.stdout(Stdio::null()).stderr(Stdio::null()).status();
    quiet(Command::new("fusermount3").arg("-u").arg(at)).is_ok_and(|s| s.success())
        || quiet(Command::new("umount").arg("-l").arg(at)).is_ok_and(|s| s.success())
}

/// An sshfs mount of `<root>/back` on `<root>/mnt`; unmounted on drop, whatever happened.
struct Sshfs {
    back: PathBuf,
    mnt: PathBuf,
    child: Child,
}

impl Sshfs {
    /// `deny`: the sftp-server requests refused (its `-P`), "" for none.
    fn mount(name: &str, deny: &str) -> Sshfs {
        let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
        // A mount a killed earlier run left behind would make the folder unremovable.
        unmount(&root.join("mnt"));
        let root = scratch(name).canonicalize().unwrap();
        let (back, mnt) = (root.join("back"), root.join("mnt"));
        std::fs::create_dir(&back).unwrap();
        std::fs::create_dir(&mnt).unwrap();
        assert!(
            Path::new(SFTP_SERVER).exists(),
            "{SFTP_SERVER} is missing: install openssh-sftp-server (scripts/setup.sh)"
        );
        let deny = if deny.is_empty() {
            String::new()
        } else {
            format!(" -P {deny}")
        };
        let script = root.join("sftp.sh");
        write(&script, &format!("#!/bin/sh\nexec {SFTP_SERVER}{deny}\n"));
        let mut perms = std::fs::metadata(&script).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
        std::fs::set_permissions(&script, perms).unwrap();
        let log = root.join("sshfs.log");
        let child = Command::new("sshfs")
            .arg("-f")
            .arg("-o")
            .arg(format!("ssh_command={}", script.display()))
            .arg(format!("localhost:{}", back.display()))
            .arg(&mnt)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot run sshfs ({e}): install sshfs (scripts/setup.sh installs it)")
            });
        let mut m = Sshfs { back, mnt, child };
        let deadline = Instant::now() + Duration::from_secs(30);
        while !mounted(&m.mnt) {
            if let Some(status) = m.child.try_wait().unwrap() {
                panic!(
                    "sshfs exited ({status}) without mounting {}: {}",
                    m.mnt.display(),
                    std::fs::read_to_string(&log).unwrap_or_default()
                );
            }
            assert!(Instant::now() < deadline, "sshfs did not mount in 30 s");
            std::thread::sleep(Duration::from_millis(20));
        }
        m
    }

    /// A run folder `run` with `run.yaml` (resolved, as `runner train` would write it, unless
    /// `raw`), made in the backing folder; its path through the mount.
    fn run_folder(&self, raw: bool) -> PathBuf {
        let d = self.back.join("run");
        std::fs::create_dir(&d).unwrap();
        write(&d.join("run.yaml"), spec());
        if !raw {
            let resolved = RunSpec::load(&d.join("run.yaml")).unwrap().to_yaml();
            assert_ne!(resolved, spec(), "the raw spec is already resolved");
            write(&d.join("run.yaml"), &resolved);
        }
        self.mnt.join("run")
    }
}

impl Drop for Sshfs {
    fn drop(&mut self) {
        let gone = unmount(&self.mnt);
        let _ = self.child.kill();
        let _ = self.child.wait();
        if !gone && !std::thread::panicking() {
            panic!("cannot unmount {}", self.mnt.display());
        }
    }
}

/// Every file of a folder and its subfolders (a run's `tb/`) with its bytes, sorted.
fn snapshot(d: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        if e.file_type().unwrap().is_dir() {
            for (inner, bytes) in snapshot(&e.path()) {
                v.push((format!("{name}/{inner}"), bytes));
            }
        } else {
            v.push((name, std::fs::read(e.path()).unwrap()));
        }
    }
    v.sort();
    v
}

/// `runner train` of `dir`: exit code and stderr, bounded in time.
fn train(dir: &Path) -> (Option<i32>, String) {
    let mut child = runner()
        .args(["train", "--quiet"])
        .arg(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut err, &mut s).unwrap();
        s
    });
    let deadline = Instant::now() + Duration::from_secs(120);
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("runner train {} ran past 120 s", dir.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (code, reader.join().unwrap())
}

/// Fails `dir` on the mount `m` and checks what stderr says and that the folder is unchanged;
/// returns stderr.
fn refused(m: &Sshfs, dir: &Path, says: &[String]) -> String {
    let before = snapshot(&m.back.join("run"));
    let (code, err) = train(dir);
    assert_eq!(code, Some(1), "{err}");
    for s in says {
        assert!(err.contains(s.as_str()), "stderr lacks {s:?}:\n{err}");
    }
    assert_eq!(
        snapshot(&m.back.join("run")),
        before,
        "the run folder changed:\n{err}"
    );
    assert!(!m.back.join("run/train.csv").exists());
    err
}

/// After the mount is gone, the same folder trains on the backing (local) filesystem: it was
/// left whole, and what failed was the filesystem.
fn trains_locally(back: &Path) {
    let (code, err) = train(&back.join("run"));
    assert_eq!(code, Some(0), "{err}");
    assert!(back.join("run/train.csv").exists());
    let left: Vec<_> = snapshot(&back.join("run"))
        .into_iter()
        .map(|(n, _)| n)
        .filter(|n| n.starts_with("train.lock"))
        .collect();
    assert!(left.is_empty(), "lock files left behind: {left:?}");
}

#[test]
fn an_sshfs_without_hard_links_is_named_and_nothing_is_written() {
    if !fuse_present() {
        return;
    }
    let m = Sshfs::mount("lock_fs_no_link", "hardlink");
    let dir = m.run_folder(false);
    let d = dir.display();
    refused(
        &m,
        &dir,
        &[
            format!("error: cannot lock the run folder {d}: link(2) from {d}/train.lock."),
            format!(".new to {d}/train.lock failed: Operation not permitted (os error 1, EPERM)"),
            "The lock needs hard links (link(2)) in the run folder's filesystem".into(),
            format!("(a fuse.sshfs filesystem mounted at {})", m.mnt.display()),
            "nothing was trained or changed".into(),
            "--out DIR".into(),
        ],
    );
    let back = m.back.clone();
    drop(m);
    trains_locally(&back);
}

#[test]
fn an_sshfs_link_whose_names_have_their_own_inodes_is_named() {
    if !fuse_present() {
        return;
    }
    // Hard links work, but sshfs numbers each name apart: the holder's every check would find
    // another file under train.lock (the runner used to exit 4, "lost the lock", at its first
    // write).
    let m = Sshfs::mount("lock_fs_inodes", "");
    let dir = m.run_folder(false);
    let d = dir.display();
    let err = refused(
        &m,
        &dir,
        &[
            format!("error: cannot lock the run folder {d}: link(2) from {d}/train.lock."),
            format!(".new to {d}/train.lock succeeded, but stat(2) gives the new name device "),
            "one device and inode number under both names".into(),
            "fuse.sshfs filesystem".into(),
            "nothing was trained or changed".into(),
        ],
    );
    assert!(!err.contains("lost the lock"), "{err}");
    drop(m);
}

#[test]
fn an_sshfs_without_rename_over_a_file_is_named() {
    if !fuse_present() {
        return;
    }
    let m = Sshfs::mount("lock_fs_no_rename", "posix-rename");
    // A run.yaml still to be resolved is replaced before the lock is taken: that rename says it.
    let dir = m.run_folder(true);
    let d = dir.display();
    refused(
        &m,
        &dir,
        &[
            format!("error: rename(2) of {d}/run.yaml."),
            format!(
                ".tmp over the existing {d}/run.yaml failed: Operation not permitted (os error \
                 1, EPERM). The run needs rename over an existing file (rename(2))"
            ),
        ],
    );
    // A resolved one (written through the mount, whose attribute cache would not see a change
    // behind it): the lock's own check, before anything else.
    let resolved = RunSpec::load(&m.back.join("run/run.yaml"))
        .unwrap()
        .to_yaml();
    write(&dir.join("run.yaml"), &resolved);
    assert_eq!(
        std::fs::read_to_string(m.back.join("run/run.yaml")).unwrap(),
        resolved
    );
    refused(
        &m,
        &dir,
        &[
            format!("error: cannot lock the run folder {d}: rename(2) of {d}/train.lock."),
            format!(".probe over the existing {d}/train.lock."),
            ".new failed: Operation not permitted (os error 1, EPERM). The run needs rename over \
             an existing file"
                .into(),
            "nothing was trained or changed".into(),
        ],
    );
    let back = m.back.clone();
    drop(m);
    trains_locally(&back);
}
