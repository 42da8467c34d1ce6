//! What a run folder needs from its filesystem, checked when the lock is taken: hard links that
//! are one file under one inode number with a link count, and rename over an existing file.
//! Some FUSE filesystems lack them (sshfs numbers each name of a file separately and, against an
//! SFTP server without OpenSSH's `hardlink` and `posix-rename` extensions, has neither). A
//! filesystem that lacks one is named with the call that failed, its path and errno, so that a
//! run never trains unlocked and never fails later for a reason nobody can see.

use std::fs::{File, Metadata};
use std::io;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// What to do on a filesystem that lacks what the run folder needs.
const ADVICE: &str = "put the run folder on a filesystem with hard links and rename over \
                      existing files (a local disk, NFS, Lustre): `runner train SPEC --out \
                      DIR`, `runner sweep FILE --out DIR`";

/// The errno's symbolic name, for the errors a filesystem gives for what it cannot do (and a few
/// others a run folder meets).
pub fn errno_name(e: &io::Error) -> Option<&'static str> {
    Some(match e.raw_os_error()? {
        1 => "EPERM",
        2 => "ENOENT",
        5 => "EIO",
        13 => "EACCES",
        17 => "EEXIST",
        18 => "EXDEV",
        28 => "ENOSPC",
        30 => "EROFS",
        31 => "EMLINK",
        38 => "ENOSYS",
        95 => "EOPNOTSUPP",
        116 => "ESTALE",
        122 => "EDQUOT",
        _ => return None,
    })
}

/// `e` with its errno's name: "Operation not permitted (os error 1, EPERM)".
pub fn show(e: &io::Error) -> String {
    match (e.raw_os_error(), errno_name(e)) {
        (Some(n), Some(name)) => format!("{} (os error {n}, {name})", strip_os_error(e)),
        _ => e.to_string(),
    }
}

fn strip_os_error(e: &io::Error) -> String {
    let s = e.to_string();
    match s.rfind(" (os error ") {
        Some(i) => s[..i].to_string(),
        None => s,
    }
}

/// The errors by which a filesystem says it cannot do an operation at all (rather than that
/// this one failed): EPERM (link(2) on a filesystem without hard links, and what FUSE turns an
/// unimplemented link into), ENOSYS, EOPNOTSUPP, and EXDEV (union filesystems).
pub fn is_unsupported(e: &io::Error) -> bool {
    matches!(e.raw_os_error(), Some(1 | 18 | 38 | 95))
}

/// " (a fuse.sshfs filesystem mounted at /mnt/x)", from `/proc/self/mountinfo`; empty if
/// unknown.
pub fn filesystem_of(path: &Path) -> String {
    let Ok(path) = path.canonicalize() else {
        return String::new();
    };
    let Ok(table) = std::fs::read_to_string("/proc/self/mountinfo") else {
        return String::new();
    };
    match mount_of(&path, &table) {
        Some((fstype, at)) => format!(" (a {fstype} filesystem mounted at {})", at.display()),
        None => String::new(),
    }
}

/// The filesystem type and mount point of the longest mount point over `path` in a mountinfo
/// table (the last one mounted there, if several are).
fn mount_of(path: &Path, table: &str) -> Option<(String, PathBuf)> {
    let mut best: Option<(String, PathBuf)> = None;
    for line in table.lines() {
        let mut fields = line.split(' ');
        let Some(at) = fields.nth(4).map(unescape) else {
            continue;
        };
        let Some(fstype) = line
            .split_once(" - ")
            .and_then(|(_, rest)| rest.split(' ').next())
        else {
            continue;
        };
        let at = PathBuf::from(at);
        let longer = best
            .as_ref()
            .is_none_or(|(_, b)| at.components().count() >= b.components().count());
        if path.starts_with(&at) && longer {
            best = Some((fstype.to_string(), at));
        }
    }
    best
}

/// Mountinfo escapes space, tab, newline and backslash as `\ooo`.
fn unescape(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let octal = b
            .get(i + 1..i + 4)
            .filter(|d| d.iter().all(|c| (b'0'..=b'7').contains(c)));
        match (b[i], octal) {
            (b'\\', Some(d)) => {
                out.push(d.iter().fold(0u8, |n, c| n.wrapping_mul(8) + (c - b'0')));
                i += 4;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The error for a link(2) that failed for another reason than an existing `train.lock`.
pub fn link_failed(dir: &Path, tmp: &Path, lock: &Path, e: &io::Error) -> anyhow::Error {
    let call = format!(
        "link(2) from {} to {} failed: {}",
        tmp.display(),
        lock.display(),
        show(e)
    );
    if is_unsupported(e) {
        anyhow::anyhow!(
            "cannot lock the run folder {}: {call}. The lock needs hard links (link(2)) in the \
             run folder's filesystem, and this one{} makes none; nothing was trained or changed: \
             {ADVICE}",
            dir.display(),
            filesystem_of(dir)
        )
    } else {
        anyhow::anyhow!("cannot lock the run folder {}: {call}", dir.display())
    }
}

/// Checks that the link just made from `tmp` (open as `file`) to `lock` is one file: the same
/// device and inode under both names and a link count of 2. The lock tells its own `train.lock`
/// from another process's by device and inode, and a link whose reply was lost by the link
/// count, so on a filesystem without these it would hold nothing.
pub fn check_link(dir: &Path, file: &File, tmp: &Path, lock: &Path) -> anyhow::Result<()> {
    let own = file
        .metadata()
        .map_err(|e| anyhow::anyhow!("cannot fstat(2) {}: {}", tmp.display(), show(&e)))?;
    let there = std::fs::metadata(lock)
        .map_err(|e| anyhow::anyhow!("cannot stat(2) {}: {}", lock.display(), show(&e)))?;
    let Some(what) = link_mismatch(&own, &there) else {
        return Ok(());
    };
    anyhow::bail!(
        "cannot lock the run folder {}: link(2) from {} to {} succeeded, but {what}. The lock \
         needs hard links that are one file, with one device and inode number under both names \
         and a link count, in the run folder's filesystem (it tells its own train.lock from \
         another process's by device and inode), and this one{} numbers them otherwise \
         (sshfs does); nothing was trained or changed: {ADVICE}",
        dir.display(),
        tmp.display(),
        lock.display(),
        filesystem_of(dir)
    )
}

/// What is wrong with two names of one file: None if they are one (and counted twice).
fn link_mismatch(own: &Metadata, there: &Metadata) -> Option<String> {
    link_mismatch_of(
        (own.dev(), own.ino(), own.nlink()),
        (there.dev(), there.ino()),
    )
}

fn link_mismatch_of(own: (u64, u64, u64), there: (u64, u64)) -> Option<String> {
    if (own.0, own.1) != there {
        return Some(format!(
            "stat(2) gives the new name device {} inode {} and the lock's own file device {} \
             inode {}",
            there.0, there.1, own.0, own.1
        ));
    }
    (own.2 != 2).then(|| format!("the file's link count is {}, not 2", own.2))
}

/// Renames a new file of this process over another (`<lock>.<suffix>.probe` over `over`, both
/// created here and removed again): checkpoints, `status.json`, `run.yaml` and the logs a resume
/// cuts back are replaced that way, so a filesystem that refuses it is named before anything is
/// written.
pub fn check_rename(dir: &Path, probe: &Path, over: &Path) -> anyhow::Result<()> {
    let made = File::create(probe)
        .map_err(|e| (probe, e))
        .and_then(|_| File::create(over).map(drop).map_err(|e| (over, e)));
    if let Err((p, e)) = made {
        let _ = std::fs::remove_file(probe);
        anyhow::bail!(
            "cannot lock the run folder {}: cannot create {}: {}",
            dir.display(),
            p.display(),
            show(&e)
        );
    }
    let renamed = std::fs::rename(probe, over);
    let _ = std::fs::remove_file(probe);
    let _ = std::fs::remove_file(over);
    match renamed {
        Ok(()) => Ok(()),
        Err(e) => Err(rename_failed(dir, probe, over, &e)),
    }
}

/// The error of a rename(2) over an existing file.
fn rename_failed(dir: &Path, from: &Path, to: &Path, e: &io::Error) -> anyhow::Error {
    anyhow::anyhow!(
        "cannot lock the run folder {}: {}",
        dir.display(),
        rename_text(from, to, true, e, "", "nothing was trained or changed: ")
    )
}

/// "rename(2) of A over the existing B failed: ...", with what the run needs when the filesystem
/// cannot do it at all (`existing`: B was there; a rename to a new name says only what failed).
pub fn rename_message(from: &Path, to: &Path, existing: bool, e: &io::Error) -> String {
    // Not a probe of this process's own files: EPERM may also be a sticky folder's doing.
    let or = " (or, in a folder with the sticky bit, the file is another user's)";
    rename_text(from, to, existing, e, or, "")
}

/// `or`: another cause of the error; `note`: what became of the run.
fn rename_text(
    from: &Path,
    to: &Path,
    existing: bool,
    e: &io::Error,
    or: &str,
    note: &str,
) -> String {
    let call = format!(
        "rename(2) of {} {} {} failed: {}",
        from.display(),
        if existing { "over the existing" } else { "to" },
        to.display(),
        show(e)
    );
    if !existing || !is_unsupported(e) {
        return call;
    }
    let dir = to.parent().unwrap_or(Path::new("."));
    format!(
        "{call}. The run needs rename over an existing file (rename(2)) in the run folder's \
         filesystem: checkpoint.bin, status.json, run.yaml, versions.json and the logs a resume \
         cuts back are replaced that way, and this one{} refuses it{or}; {note}{ADVICE}",
        filesystem_of(dir)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_call_the_path_and_the_errno() {
        let e = io::Error::from_raw_os_error(1);
        assert_eq!(show(&e), "Operation not permitted (os error 1, EPERM)");
        let msg = link_failed(
            Path::new("/r"),
            Path::new("/r/train.lock.h.1.new"),
            Path::new("/r/train.lock"),
            &e,
        )
        .to_string();
        assert!(
            msg.starts_with(
                "cannot lock the run folder /r: link(2) from /r/train.lock.h.1.new to \
                 /r/train.lock failed: Operation not permitted (os error 1, EPERM). The lock \
                 needs hard links (link(2))"
            ),
            "{msg}"
        );
        assert!(msg.contains("--out DIR"), "{msg}");
        // A failure that is not about what the filesystem can do says only what failed.
        let other = link_failed(
            Path::new("/r"),
            Path::new("/r/a"),
            Path::new("/r/b"),
            &io::Error::from_raw_os_error(13),
        )
        .to_string();
        assert!(other.ends_with("(os error 13, EACCES)"), "{other}");
        let r = rename_message(
            Path::new("/r/x.tmp"),
            Path::new("/r/x"),
            true,
            &io::Error::from_raw_os_error(38),
        );
        assert!(
            r.starts_with("rename(2) of /r/x.tmp over the existing /r/x failed: ")
                && r.contains("(os error 38, ENOSYS). The run needs rename over an existing file"),
            "{r}"
        );
    }

    #[test]
    fn a_link_with_its_own_inode_or_one_link_is_not_a_hard_link() {
        assert_eq!(link_mismatch_of((5, 9, 2), (5, 9)), None);
        let m = link_mismatch_of((5, 4, 1), (5, 5)).unwrap();
        assert_eq!(
            m,
            "stat(2) gives the new name device 5 inode 5 and the lock's own file device 5 inode 4"
        );
        assert_eq!(
            link_mismatch_of((5, 9, 1), (5, 9)).unwrap(),
            "the file's link count is 1, not 2"
        );
    }

    #[test]
    fn the_mount_of_a_path_is_its_longest_mount_point() {
        let table = "22 1 0:21 / / rw - ext4 /dev/vda1 rw\n\
                     30 22 0:40 / /mnt/my\\040dir rw,nosuid - fuse.sshfs localhost:/x rw\n\
                     31 22 0:41 / /mnt/myother rw - tmpfs tmpfs rw\n";
        let at = |p: &str| mount_of(Path::new(p), table);
        assert_eq!(
            at("/mnt/my dir/run"),
            Some(("fuse.sshfs".into(), PathBuf::from("/mnt/my dir")))
        );
        assert_eq!(at("/mnt/my"), Some(("ext4".into(), PathBuf::from("/"))));
        assert_eq!(
            at("/mnt/myother"),
            Some(("tmpfs".into(), PathBuf::from("/mnt/myother")))
        );
    }
}
