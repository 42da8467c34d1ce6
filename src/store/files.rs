//! Writing files so that nothing is lost: atomic replacement, whole appends, cut-backs to a
//! checkpoint, and an existence check that never mistakes an I/O error for "absent".

use anyhow::{Context, Result};
use std::fs::File;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

/// `<name>.<host>.<pid>.tmp`: a temporary name beside `path` that no other process uses.
fn temp_name(path: &Path) -> PathBuf {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.tmp", super::lock::process_suffix()));
    PathBuf::from(tmp)
}

/// Writes a file under a temporary name of this process's own (`<name>.<host>.<pid>.tmp`),
/// syncs it and renames it into place. On failure the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = write_temp(path, bytes)?;
    rename_into_place(&tmp, path)
}

/// The first half of [`write_atomic`]: `bytes` written and synced under `path`'s temporary
/// name, which is returned (removed again on failure).
pub fn write_temp(path: &Path, bytes: &[u8]) -> io::Result<PathBuf> {
    let tmp = temp_name(path);
    let written = File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    match written {
        Ok(()) => Ok(tmp),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// The second half of [`write_atomic`]: renames `tmp` to `path` and syncs the folder.
pub fn rename_into_place(tmp: &Path, path: &Path) -> io::Result<()> {
    if let Err(e) = std::fs::rename(tmp, path) {
        let _ = std::fs::remove_file(tmp);
        // A filesystem that cannot rename over a file at all is named (with what the run
        // needs); any other error stays as it is (ENOSPC is recognised by its errno).
        if super::fs_caps::is_unsupported(&e) {
            let existing = std::fs::symlink_metadata(path).is_ok();
            let why = super::fs_caps::rename_message(tmp, path, existing, &e);
            return Err(io::Error::new(e.kind(), why));
        }
        return Err(e);
    }
    if let Some(dir) = path.parent() {
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// ENOSPC or EDQUOT: the filesystem or the quota is full.
pub fn is_out_of_space(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(28) | Some(122))
}

/// Whether `path` exists. Only NotFound means absent: any other error (EIO, ESTALE on a soft
/// NFS mount, a Lustre eviction) fails with its reason, so that nothing is decided from it.
pub fn present(path: &Path) -> Result<bool> {
    match std::fs::metadata(path) {
        Ok(_) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e).with_context(|| {
            format!(
                "cannot tell whether {} exists; refusing to change the run folder until it \
                 reads again",
                path.display()
            )
        }),
    }
}

/// Deletes `path`; an absent file is not an error.
pub fn remove_if_present(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("cannot delete {}", path.display())),
    }
}

/// Appends `bytes` at the end of `file` (opened for append), whose length should be
/// `expected`; on failure (a full disk) cuts it back to `expected`, so no torn record stays.
pub fn append_whole(
    file: &mut File,
    path: &Path,
    bytes: &[u8],
    expected: &mut u64,
) -> io::Result<()> {
    super::fault::torn_append(path, bytes, |half| {
        let _ = file.write_all(half).and_then(|()| file.flush());
    });
    match file.write_all(bytes).and_then(|()| file.flush()) {
        Ok(()) => {
            *expected += bytes.len() as u64;
            Ok(())
        }
        Err(e) => {
            let _ = file.set_len(*expected);
            Err(io::Error::new(e.kind(), format!("{}: {e}", path.display())))
        }
    }
}

/// Fails unless `file` has `expected` bytes.
pub fn check_length(file: &File, path: &Path, expected: u64) -> io::Result<()> {
    let now = file.metadata()?.len();
    if now != expected {
        return Err(io::Error::other(format!(
            "{} has {now} bytes but this process wrote {expected}: another process is writing \
             this run folder",
            path.display()
        )));
    }
    Ok(())
}

/// Cuts a file back to its first `len` bytes (resume drops rows written after the
/// checkpoint). The kept bytes go to a new file renamed into place, so a process that still has
/// the old file open (a frozen former lock holder waking up) writes only into a file nobody
/// reads any more.
pub fn cut_back(path: &Path, len: u64) -> io::Result<()> {
    let mut old = File::open(path).map_err(|e| {
        io::Error::new(
            e.kind(),
            format!(
                "{}: {e} (the checkpoint recorded {len} bytes of it; restore it or delete the \
                 checkpoint to start over)",
                path.display()
            ),
        )
    })?;
    let now = old.metadata()?.len();
    if now < len {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "{} has {now} bytes but the checkpoint recorded {len}: it was changed or truncated",
                path.display()
            ),
        ));
    }
    let tmp = temp_name(path);
    let copied = File::create(&tmp).and_then(|mut new| {
        let n = io::copy(&mut (&mut old).take(len), &mut new)?;
        if n != len {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                format!("{} ended after {n} of {len} bytes", path.display()),
            ));
        }
        new.sync_all()
    });
    if let Err(e) = copied {
        let _ = std::fs::remove_file(&tmp);
        return Err(io::Error::new(e.kind(), format!("{}: {e}", tmp.display())));
    }
    rename_into_place(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::OpenOptions;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("panda_rl_files_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn cut_back_keeps_the_prefix_and_fences_off_an_old_writer() {
        let d = scratch("cut_back");
        let p = d.join("log.csv");
        std::fs::write(&p, b"h\n1\n2\n3\n").unwrap();
        let mut stale = OpenOptions::new().append(true).open(&p).unwrap();
        cut_back(&p, 4).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"h\n1\n");
        // The old descriptor's late row lands in the replaced file, not in the live one.
        stale.write_all(b"9\n").unwrap();
        let mut live = OpenOptions::new().append(true).open(&p).unwrap();
        live.write_all(b"2\n").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"h\n1\n2\n");
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            1,
            "a temporary file stayed"
        );
        let err = cut_back(&p, 7).unwrap_err().to_string();
        assert!(
            err.contains("has 6 bytes but the checkpoint recorded 7"),
            "{err}"
        );
        assert_eq!(std::fs::read(&p).unwrap(), b"h\n1\n2\n");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
