//! Writing files so that nothing is lost: atomic replacement, whole appends, cut-backs to a
//! checkpoint, and an existence check that never mistakes an I/O error for "absent".

use anyhow::{Context, Result};
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::Path;

/// Writes a file under a temporary name of this process's own (`<name>.<host>.<pid>.tmp`),
/// syncs it and renames it into place. On failure the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.tmp", super::lock::process_suffix()));
    let tmp = std::path::PathBuf::from(tmp);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if let Some(dir) = path.parent() {
        if let Ok(d) = std::fs::File::open(dir) {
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

/// Appends `bytes` at the end of `file` (opened for append), whose length should be
/// `expected`; on failure (a full disk) cuts it back to `expected`, so no torn record stays.
pub fn append_whole(
    file: &mut File,
    path: &Path,
    bytes: &[u8],
    expected: &mut u64,
) -> io::Result<()> {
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

/// Cuts a file back to `len` bytes (resume drops rows written after the checkpoint).
pub fn truncate_file(path: &Path, len: u64) -> io::Result<()> {
    let f = OpenOptions::new().write(true).open(path).map_err(|e| {
        io::Error::new(
            e.kind(),
            format!(
                "{}: {e} (the checkpoint recorded {len} bytes of it; restore it or delete the \
                 checkpoint to start over)",
                path.display()
            ),
        )
    })?;
    let now = f.metadata()?.len();
    if now < len {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "{} has {now} bytes but the checkpoint recorded {len}: it was changed or truncated",
                path.display()
            ),
        ));
    }
    f.set_len(len)?;
    f.sync_data()
}
