use super::{MjError, Model};
use serde::{Deserialize, Serialize};

/// Everything that determines how a simulation continues: the physical state (time, qpos, qvel,
/// act, qacc_warmstart) and the inputs (ctrl, applied forces, mocap poses, userdata).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct State {
    pub time: f64,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub act: Vec<f64>,
    pub qacc_warmstart: Vec<f64>,
    pub ctrl: Vec<f64>,
    pub qfrc_applied: Vec<f64>,
    pub xfrc_applied: Vec<f64>,
    pub mocap_pos: Vec<f64>,
    pub mocap_quat: Vec<f64>,
    pub userdata: Vec<f64>,
}

impl State {
    fn fields(&self) -> [(&'static str, &[f64]); 10] {
        [
            ("qpos", &self.qpos),
            ("qvel", &self.qvel),
            ("act", &self.act),
            ("qacc_warmstart", &self.qacc_warmstart),
            ("ctrl", &self.ctrl),
            ("qfrc_applied", &self.qfrc_applied),
            ("xfrc_applied", &self.xfrc_applied),
            ("mocap_pos", &self.mocap_pos),
            ("mocap_quat", &self.mocap_quat),
            ("userdata", &self.userdata),
        ]
    }

    pub(super) fn check_fits(&self, m: &Model) -> Result<(), MjError> {
        let expected = [
            m.nq(),
            m.nv(),
            m.na(),
            m.nv(),
            m.nu(),
            m.nv(),
            6 * m.nbody(),
            3 * m.nmocap(),
            4 * m.nmocap(),
            m.nuserdata(),
        ];
        for ((name, v), n) in self.fields().iter().zip(expected) {
            if v.len() != n {
                return Err(MjError::StateMismatch(format!(
                    "{name} has {} values, model {} needs {n}",
                    v.len(),
                    m.source()
                )));
            }
        }
        Ok(())
    }

    /// The same digest as [`super::Data::state_digest`] of the data this state was taken from.
    pub fn digest(&self) -> u64 {
        let mut h = Digest::new();
        h.add(&[self.time]);
        for (_, v) in self.fields() {
            h.add(v);
        }
        h.finish()
    }

    /// Little-endian binary encoding: per field a u32 length and the f64 values.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&self.time.to_le_bytes());
        for (_, v) in self.fields() {
            out.extend_from_slice(&(v.len() as u32).to_le_bytes());
            for x in v {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out
    }

    /// Decodes [`State::to_bytes`]; returns the state and the number of bytes read.
    pub fn from_bytes(bytes: &[u8]) -> Result<(State, usize), String> {
        let mut pos = 0usize;
        let mut take = |n: usize| -> Result<&[u8], String> {
            let s = bytes
                .get(pos..pos + n)
                .ok_or_else(|| format!("state truncated at byte {pos}"))?;
            pos += n;
            Ok(s)
        };
        let time = f64::from_le_bytes(take(8)?.try_into().unwrap());
        let mut vecs: Vec<Vec<f64>> = Vec::with_capacity(10);
        for _ in 0..10 {
            let n = u32::from_le_bytes(take(4)?.try_into().unwrap()) as usize;
            if n > (1 << 24) {
                return Err(format!("state field length {n} is implausible"));
            }
            let raw = take(8 * n)?;
            vecs.push(
                raw.chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            );
        }
        let mut it = vecs.into_iter();
        let mut next = || it.next().unwrap();
        let s = State {
            time,
            qpos: next(),
            qvel: next(),
            act: next(),
            qacc_warmstart: next(),
            ctrl: next(),
            qfrc_applied: next(),
            xfrc_applied: next(),
            mocap_pos: next(),
            mocap_quat: next(),
            userdata: next(),
        };
        Ok((s, pos))
    }
}

/// FNV-1a over 64-bit words with a final avalanche; stable across runs and platforms.
pub(crate) struct Digest(u64);

impl Digest {
    pub(crate) fn new() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }

    pub(crate) fn add(&mut self, values: &[f64]) {
        self.word(values.len() as u64);
        for v in values {
            self.word(v.to_bits());
        }
    }

    fn word(&mut self, w: u64) {
        self.0 ^= w;
        self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
    }

    pub(crate) fn finish(&self) -> u64 {
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}
