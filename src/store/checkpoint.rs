//! A checkpoint: named binary sections in one file, written atomically, with a checksum.
//!
//! Layout: magic `PRLCKPT1`, section count (u64), then per section a name and a byte blob
//! (each length-prefixed), then a 64-bit hash of everything before it.

use super::codec::{hash_bytes, Dec, Enc};
use std::collections::BTreeMap;
use std::path::Path;
use tch::{Kind, Tensor};

const MAGIC: &[u8; 8] = b"PRLCKPT1";

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read checkpoint {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("checkpoint {path} is corrupt or truncated: {reason}")]
    Corrupt { path: String, reason: String },
    #[error("checkpoint has no section '{0}'")]
    Missing(String),
    #[error("checkpoint section '{section}': {reason}")]
    Section { section: String, reason: String },
}

#[derive(Default, Debug, Clone, PartialEq)]
pub struct Checkpoint {
    sections: BTreeMap<String, Vec<u8>>,
}

impl Checkpoint {
    pub fn new() -> Self {
        Checkpoint::default()
    }

    pub fn put(&mut self, name: &str, bytes: Vec<u8>) {
        self.sections.insert(name.to_string(), bytes);
    }

    pub fn get(&self, name: &str) -> Result<&[u8], CheckpointError> {
        self.sections
            .get(name)
            .map(Vec::as_slice)
            .ok_or_else(|| CheckpointError::Missing(name.to_string()))
    }

    pub fn has(&self, name: &str) -> bool {
        self.sections.contains_key(name)
    }

    pub fn put_json<T: serde::Serialize>(&mut self, name: &str, value: &T) {
        self.put(name, serde_json::to_vec(value).expect("serialisable"));
    }

    pub fn get_json<T: serde::de::DeserializeOwned>(
        &self,
        name: &str,
    ) -> Result<T, CheckpointError> {
        serde_json::from_slice(self.get(name)?).map_err(|e| CheckpointError::Section {
            section: name.to_string(),
            reason: e.to_string(),
        })
    }

    /// Stores f32 tensors with their names and shapes (copied to contiguous CPU memory).
    pub fn put_tensors(&mut self, name: &str, tensors: &[(String, Tensor)]) {
        let mut e = Enc::new();
        e.u64(tensors.len() as u64);
        for (n, t) in tensors {
            let t = t.to_kind(Kind::Float).contiguous();
            let shape: Vec<u64> = t.size().iter().map(|&d| d as u64).collect();
            let mut data = vec![0f32; t.numel()];
            t.copy_data(&mut data, t.numel());
            e.str(n).u64s(&shape).f32s(&data);
        }
        self.put(name, e.finish());
    }

    /// Reads what [`Checkpoint::put_tensors`] stored.
    pub fn get_tensors(&self, name: &str) -> Result<Vec<(String, Tensor)>, CheckpointError> {
        let section_err = |reason: String| CheckpointError::Section {
            section: name.to_string(),
            reason,
        };
        let bytes = self.get(name)?;
        let mut d = Dec::new(bytes, "tensor section");
        let n = d.u64().map_err(section_err)?;
        let mut out = Vec::new();
        for _ in 0..n {
            let tname = d.str().map_err(section_err)?;
            let shape: Vec<i64> = d
                .u64s()
                .map_err(section_err)?
                .iter()
                .map(|&s| s as i64)
                .collect();
            let data = d.f32s().map_err(section_err)?;
            let numel: i64 = shape.iter().product();
            if numel as usize != data.len() {
                return Err(section_err(format!(
                    "tensor {tname}: shape {shape:?} does not match {} values",
                    data.len()
                )));
            }
            out.push((tname, Tensor::of_slice(&data).reshape(&shape)));
        }
        d.finish().map_err(section_err)?;
        Ok(out)
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut e = Enc::new();
        e.buf.extend_from_slice(MAGIC);
        e.u64(self.sections.len() as u64);
        for (n, b) in &self.sections {
            e.str(n).bytes(b);
        }
        let h = hash_bytes(&e.buf);
        e.u64(h);
        e.finish()
    }

    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Checkpoint, CheckpointError> {
        let corrupt = |reason: String| CheckpointError::Corrupt {
            path: path.to_string(),
            reason,
        };
        if bytes.len() < MAGIC.len() + 16 || &bytes[..8] != MAGIC {
            return Err(corrupt("not a panda-rl checkpoint (bad header)".into()));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let stored = u64::from_le_bytes(tail.try_into().unwrap());
        if hash_bytes(body) != stored {
            return Err(corrupt("checksum mismatch".into()));
        }
        let mut d = Dec::new(&body[8..], "checkpoint");
        let n = d.u64().map_err(corrupt)?;
        let mut sections = BTreeMap::new();
        for _ in 0..n {
            let name = d.str().map_err(corrupt)?;
            let blob = d.bytes().map_err(corrupt)?.to_vec();
            sections.insert(name, blob);
        }
        d.finish().map_err(corrupt)?;
        Ok(Checkpoint { sections })
    }

    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
            path: shown.clone(),
            source,
        })?;
        Checkpoint::from_bytes(&bytes, &shown)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A JSON section gives back every f64 bit for bit (a loss sum saved mid-episode must
    /// continue exactly; serde_json's default float parsing is only close).
    #[test]
    fn json_sections_keep_every_f64_bit() {
        use rand::Rng as _;
        let mut rng = crate::rng::stream(9, "checkpoint-json-test", 0);
        let values: Vec<f64> = (0..20_000)
            .map(|i| {
                let x: f64 = rng.gen_range(0.0..1.0);
                x * 10f64.powi(i % 40 - 20)
            })
            .collect();
        let mut c = Checkpoint::new();
        c.put_json("floats", &values);
        let back: Vec<f64> = Checkpoint::from_bytes(&c.to_bytes(), "test")
            .unwrap()
            .get_json("floats")
            .unwrap();
        let differ = values
            .iter()
            .zip(&back)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count();
        assert_eq!(differ, 0, "{differ} of {} values changed", values.len());
    }

    #[test]
    fn round_trip_and_corruption_detected() {
        let mut c = Checkpoint::new();
        c.put("a", vec![1, 2, 3]);
        c.put_json("meta", &vec![1u32, 2]);
        c.put_tensors(
            "t",
            &[(
                "w".into(),
                Tensor::of_slice(&[1f32, 2., 3., 4.]).reshape(&[2, 2]),
            )],
        );
        let b = c.to_bytes();
        let back = Checkpoint::from_bytes(&b, "x").unwrap();
        assert_eq!(back, c);
        let t = back.get_tensors("t").unwrap();
        assert_eq!(t[0].1.size(), vec![2, 2]);
        let mut bad = b.clone();
        bad[12] ^= 1;
        assert!(Checkpoint::from_bytes(&bad, "x")
            .unwrap_err()
            .to_string()
            .contains("checksum"));
        let e = Checkpoint::from_bytes(&b[..b.len() - 3], "x")
            .unwrap_err()
            .to_string();
        assert!(e.contains("corrupt or truncated"), "{e}");
    }
}
