//! Append-only CSV logs, flushed per row, that can be cut back to a checkpoint.

use super::files::{append_whole, check_length};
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
    /// Bytes the file should have: its length at open plus what this process appended.
    expected: u64,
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
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)?;
        if file.metadata()?.len() > 0 {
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
        let expected = file.metadata()?.len();
        Ok(CsvLog {
            file,
            path: path.to_path_buf(),
            expected,
        })
    }

    /// Appends a row; a row that could not be written whole is cut off again.
    pub fn append(&mut self, fields: &[String]) -> io::Result<()> {
        let mut line = fields.join(",");
        line.push('\n');
        append_whole(
            &mut self.file,
            &self.path,
            line.as_bytes(),
            &mut self.expected,
        )
    }

    /// Fails if the file's length is not what this process wrote (another process writes it).
    pub fn check_untouched(&self) -> io::Result<()> {
        check_length(&self.file, &self.path, self.expected)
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
}

/// Reads a CSV written by [`CsvLog`] into (header, rows); every row has the header's width,
/// or the error names the file and the line.
pub fn read_csv(path: &Path) -> io::Result<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path)?;
    parse_csv(path, &text)
}

/// As [`read_csv`], but a last row cut short (no final newline: a crash or a full disk while
/// it was written) is left out and described in the third value.
pub type WholeRows = (Vec<String>, Vec<Vec<String>>, Option<String>);
pub fn read_csv_whole_rows(path: &Path) -> io::Result<WholeRows> {
    let text = std::fs::read_to_string(path)?;
    let (whole, torn) = match text.rfind('\n') {
        Some(i) if i + 1 < text.len() => (&text[..=i], Some(text.len() - i - 1)),
        None if !text.is_empty() => ("", Some(text.len())),
        _ => (text.as_str(), None),
    };
    let (h, rows) = parse_csv(path, whole)?;
    let note = torn.map(|n| {
        format!(
            "{}: the last row is torn ({n} bytes without a newline); reported up to its last \
             whole row",
            path.display()
        )
    });
    Ok((h, rows, note))
}

fn parse_csv(path: &Path, text: &str) -> io::Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        if l.is_empty() {
            continue;
        }
        let row: Vec<String> = l.split(',').map(str::to_string).collect();
        if row.len() != header.len() {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "{} line {}: {} fields, the header has {}",
                    path.display(),
                    i + 2,
                    row.len(),
                    header.len()
                ),
            ));
        }
        rows.push(row);
    }
    Ok((header, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_csv_rejects_a_row_of_the_wrong_width() {
        let dir = std::env::temp_dir().join(format!("panda_rl_csv_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.csv");
        std::fs::write(&p, "a,b,c\n1,2,3\n\n4,5,6\n").unwrap();
        let (h, rows) = read_csv(&p).unwrap();
        assert_eq!(h, ["a", "b", "c"]);
        assert_eq!(rows, [["1", "2", "3"], ["4", "5", "6"]]);
        std::fs::write(&p, "a,b,c\n1,2,3\n4,5\n").unwrap();
        let e = read_csv(&p).unwrap_err().to_string();
        assert!(
            e.contains("m.csv line 3: 2 fields, the header has 3"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
