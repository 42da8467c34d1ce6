//! Append-only CSV logs, flushed per row, that can be cut back to a checkpoint.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub const TRAIN_COLUMNS: &[&str] = &[
    "episode",
    "env_steps",
    "success",
    "return",
    "length",
    "exploration",
    "mean_loss",
    "gradient_steps",
    "wall_seconds",
];

pub const EVAL_COLUMNS: &[&str] = &[
    "episode",
    "env_steps",
    "success_rate",
    "mean_return",
    "mean_length",
    "wall_seconds",
];

/// A CSV file with a fixed header. Rows are written whole and flushed at once.
pub struct CsvLog {
    file: File,
    path: PathBuf,
}

/// A number as written to CSV: shortest round-trip form; NaN as an empty field.
pub fn fmt_num(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x}")
    }
}

impl CsvLog {
    /// Creates the file with its header, or opens an existing one after checking the header.
    pub fn open(path: &Path, columns: &[&str]) -> io::Result<CsvLog> {
        let header = format!("{}\n", columns.join(","));
        let exists = path.exists();
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)?;
        if exists && file.metadata()?.len() > 0 {
            let mut first = vec![0u8; header.len()];
            file.seek(SeekFrom::Start(0))?;
            let ok = file.read_exact(&mut first).is_ok() && first == header.as_bytes();
            if !ok {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!(
                        "{} does not start with the expected header `{}`",
                        path.display(),
                        header.trim_end()
                    ),
                ));
            }
        } else {
            file.write_all(header.as_bytes())?;
            file.sync_data()?;
        }
        Ok(CsvLog {
            file,
            path: path.to_path_buf(),
        })
    }

    pub fn append(&mut self, fields: &[String]) -> io::Result<()> {
        let mut line = fields.join(",");
        line.push('\n');
        self.file.write_all(line.as_bytes())?;
        self.file.flush()
    }

    /// Current size in bytes (recorded in checkpoints).
    pub fn len(&self) -> io::Result<u64> {
        Ok(self.file.metadata()?.len())
    }

    pub fn is_empty(&self) -> io::Result<bool> {
        Ok(self.len()? == 0)
    }

    pub fn sync(&self) -> io::Result<()> {
        self.file.sync_data()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Cuts a file back to `len` bytes (resume drops rows written after the checkpoint).
pub fn truncate_file(path: &Path, len: u64) -> io::Result<()> {
    let f = OpenOptions::new().write(true).open(path)?;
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

/// Reads a CSV written by [`CsvLog`] into (header, rows).
pub fn read_csv(path: &Path) -> io::Result<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    Ok((header, rows))
}
