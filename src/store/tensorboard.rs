//! TensorBoard event files: TFRecord framing (length, masked CRC-32C, data, masked CRC-32C)
//! around `tensorflow.Event` protobuf messages (the fields TensorBoard's scalars read), written
//! whole and flushed per event, and cut back to a checkpoint like the CSV logs.

use super::files::{append_whole, check_length};
use prost::Message;
use std::fs::{File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};

/// The file's name inside its folder: TensorBoard reads files whose name holds "tfevents".
pub const EVENTS_FILE: &str = "events.out.tfevents.0.panda-rl";

/// `tensorflow.Event` (tensorflow/core/util/event.proto), the fields used here.
#[derive(Clone, PartialEq, Message)]
pub struct Event {
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    #[prost(int64, tag = "2")]
    pub step: i64,
    #[prost(oneof = "What", tags = "3, 5")]
    pub what: Option<What>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum What {
    #[prost(string, tag = "3")]
    FileVersion(String),
    #[prost(message, tag = "5")]
    Summary(Summary),
}

/// `tensorflow.Summary` (tensorflow/core/framework/summary.proto).
#[derive(Clone, PartialEq, Message)]
pub struct Summary {
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<SummaryValue>,
}

/// `tensorflow.Summary.Value` with its `simple_value` scalar.
#[derive(Clone, PartialEq, Message)]
pub struct SummaryValue {
    #[prost(string, tag = "1")]
    pub tag: String,
    #[prost(float, optional, tag = "2")]
    pub simple_value: Option<f32>,
}

fn masked_crc(bytes: &[u8]) -> u32 {
    let c = crc32c::crc32c(bytes);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One TFRecord: u64 length, its masked CRC, the data, the data's masked CRC (little-endian).
fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

/// Seconds since the Unix epoch (an event's `wall_time`).
pub fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// An append-only event file.
pub struct EventLog {
    file: File,
    path: PathBuf,
    expected: u64,
}

impl EventLog {
    /// Opens the file for appending; a new (or empty) one starts with the `brain.Event:2`
    /// version event TensorBoard expects first.
    pub fn open(path: &Path) -> io::Result<EventLog> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)?;
        let expected = file.metadata()?.len();
        let mut log = EventLog {
            file,
            path: path.to_path_buf(),
            expected,
        };
        if expected == 0 {
            log.write(&Event {
                wall_time: now(),
                step: 0,
                what: Some(What::FileVersion("brain.Event:2".into())),
            })?;
            log.file.sync_data()?;
        }
        Ok(log)
    }

    fn write(&mut self, event: &Event) -> io::Result<()> {
        let bytes = record(&event.encode_to_vec());
        append_whole(&mut self.file, &self.path, &bytes, &mut self.expected)
    }

    /// Appends one event holding `scalars` (tag, value) at `step`; non-finite values are left
    /// out (TensorBoard cannot draw them), and an event with none is not written.
    pub fn scalars(
        &mut self,
        step: u64,
        wall_time: f64,
        scalars: &[(String, f64)],
    ) -> io::Result<()> {
        let value: Vec<SummaryValue> = scalars
            .iter()
            .filter(|(_, v)| v.is_finite())
            .map(|(tag, v)| SummaryValue {
                tag: tag.clone(),
                simple_value: Some(*v as f32),
            })
            .collect();
        if value.is_empty() {
            return Ok(());
        }
        self.write(&Event {
            wall_time,
            step: step as i64,
            what: Some(What::Summary(Summary { value })),
        })
    }

    pub fn check_untouched(&self) -> io::Result<()> {
        check_length(&self.file, &self.path, self.expected)
    }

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

/// Reads every event of a file, checking both checksums of every record.
pub fn read_events(path: &Path) -> io::Result<Vec<Event>> {
    let bytes = std::fs::read(path)?;
    let bad = |what: String| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{}: {what}", path.display()),
        )
    };
    let mut events = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let head = bytes
            .get(at..at + 12)
            .ok_or_else(|| bad(format!("record at byte {at} is cut short")))?;
        let len_bytes = &head[..8];
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
        if u32::from_le_bytes(head[8..12].try_into().expect("4 bytes")) != masked_crc(len_bytes) {
            return Err(bad(format!(
                "record at byte {at}: length checksum mismatch"
            )));
        }
        let data = bytes
            .get(at + 12..at + 12 + len)
            .ok_or_else(|| bad(format!("record at byte {at} is cut short")))?;
        let crc = bytes
            .get(at + 12 + len..at + 16 + len)
            .ok_or_else(|| bad(format!("record at byte {at} is cut short")))?;
        if u32::from_le_bytes(crc.try_into().expect("4 bytes")) != masked_crc(data) {
            return Err(bad(format!("record at byte {at}: data checksum mismatch")));
        }
        events.push(Event::decode(data).map_err(|e| bad(format!("record at byte {at}: {e}")))?);
        at += 16 + len;
    }
    Ok(events)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_and_its_mask_match_tensorflow() {
        // CRC-32C of "123456789" is 0xe3069283 (the standard check value).
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(
            masked_crc(b"123456789"),
            0xe306_9283u32.rotate_right(15).wrapping_add(0xa282_ead8)
        );
    }

    #[test]
    fn events_read_back_and_non_finite_values_are_left_out() {
        let dir = std::env::temp_dir().join(format!("panda_rl_tb_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let p = dir.join("tb").join(EVENTS_FILE);
        let mut log = EventLog::open(&p).unwrap();
        log.scalars(3, 1.5, &[("a/x".into(), 0.25), ("a/y".into(), f64::NAN)])
            .unwrap();
        log.scalars(4, 2.5, &[("a/y".into(), f64::INFINITY)])
            .unwrap();
        let events = read_events(&p).unwrap();
        assert_eq!(events.len(), 2);
        assert_eq!(
            events[0].what,
            Some(What::FileVersion("brain.Event:2".into()))
        );
        assert_eq!(
            events[1],
            Event {
                wall_time: 1.5,
                step: 3,
                what: Some(What::Summary(Summary {
                    value: vec![SummaryValue {
                        tag: "a/x".into(),
                        simple_value: Some(0.25)
                    }]
                }))
            }
        );
        assert_eq!(log.len().unwrap(), std::fs::metadata(&p).unwrap().len());
        let mut bytes = std::fs::read(&p).unwrap();
        let last = bytes.len() - 5;
        bytes[last] ^= 1;
        std::fs::write(&p, &bytes).unwrap();
        let e = read_events(&p).unwrap_err().to_string();
        assert!(e.contains("data checksum mismatch"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
