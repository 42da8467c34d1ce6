//! Saved episodes for `runner replay`: one append-only file of checksummed records.
//!
//! Record: magic `PRLEPIS1`, payload length (u64), payload, 64-bit hash of the payload.
//! Payload: kind, episode, evaluation index, task, task seed, initial simulator state, actions,
//! rewards, per-step state digests, per-step achieved goals, success.

use super::codec::{hash_bytes, Dec, Enc};
use crate::mujoco::State;
use std::fs::{File, OpenOptions};
use std::io;
use std::path::Path;

const MAGIC: &[u8; 8] = b"PRLEPIS1";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeKind {
    Train,
    Eval,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SavedEpisode {
    pub kind: EpisodeKind,
    /// Training episode (for evaluations: the training episode after which it ran).
    pub episode: u64,
    /// Index within the evaluation round (0 for training episodes).
    pub eval_index: u64,
    pub task: String,
    pub seed: u64,
    pub initial_state: State,
    pub action_dim: usize,
    /// steps x action_dim, as given to `Env::step` (before clipping).
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    /// Digest of the simulator state after each step.
    pub digests: Vec<u64>,
    /// steps x goal_dim: the achieved goal after each step (to say how far a replay diverged).
    pub goal_dim: usize,
    pub achieved_goals: Vec<f32>,
    pub success: bool,
}

impl SavedEpisode {
    pub fn steps(&self) -> usize {
        self.rewards.len()
    }

    pub fn label(&self) -> String {
        match self.kind {
            EpisodeKind::Train => format!("train episode {}", self.episode),
            EpisodeKind::Eval => format!(
                "evaluation after episode {} #{}",
                self.episode, self.eval_index
            ),
        }
    }

    fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new();
        e.u8(match self.kind {
            EpisodeKind::Train => 0,
            EpisodeKind::Eval => 1,
        })
        .u64(self.episode)
        .u64(self.eval_index)
        .str(&self.task)
        .u64(self.seed)
        .state(&self.initial_state)
        .u64(self.action_dim as u64)
        .f32s(&self.actions)
        .f32s(&self.rewards)
        .u64s(&self.digests)
        .u64(self.goal_dim as u64)
        .f32s(&self.achieved_goals)
        .bool(self.success);
        e.finish()
    }

    fn decode(bytes: &[u8]) -> Result<SavedEpisode, String> {
        let mut d = Dec::new(bytes, "episode record");
        let kind = match d.u8()? {
            0 => EpisodeKind::Train,
            1 => EpisodeKind::Eval,
            k => return Err(format!("episode record has unknown kind {k}")),
        };
        let ep = SavedEpisode {
            kind,
            episode: d.u64()?,
            eval_index: d.u64()?,
            task: d.str()?,
            seed: d.u64()?,
            initial_state: d.state()?,
            action_dim: d.u64()? as usize,
            actions: d.f32s()?,
            rewards: d.f32s()?,
            digests: d.u64s()?,
            goal_dim: d.u64()? as usize,
            achieved_goals: d.f32s()?,
            success: d.bool()?,
        };
        d.finish()?;
        let n = ep.rewards.len();
        if ep.digests.len() != n
            || ep.actions.len() != n * ep.action_dim
            || ep.achieved_goals.len() != n * ep.goal_dim
        {
            return Err("episode record has inconsistent lengths".into());
        }
        Ok(ep)
    }
}

/// Appends episodes to a file, flushing each.
pub struct EpisodeLog {
    file: File,
    path: std::path::PathBuf,
    /// Its length at open plus what this process appended.
    expected: u64,
}

impl EpisodeLog {
    pub fn open(path: &Path) -> io::Result<EpisodeLog> {
        let file = OpenOptions::new().append(true).create(true).open(path)?;
        let expected = file.metadata()?.len();
        Ok(EpisodeLog {
            file,
            path: path.to_path_buf(),
            expected,
        })
    }

    /// Appends a record; one that could not be written whole is cut off again.
    pub fn append(&mut self, ep: &SavedEpisode) -> io::Result<()> {
        let payload = ep.encode();
        let mut e = Enc::new();
        e.buf.extend_from_slice(MAGIC);
        e.bytes(&payload).u64(hash_bytes(&payload));
        super::files::append_whole(&mut self.file, &self.path, &e.buf, &mut self.expected)
    }

    /// Fails if the file's length is not what this process wrote (another process writes it).
    pub fn check_untouched(&self) -> io::Result<()> {
        super::files::check_length(&self.file, &self.path, self.expected)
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

/// Reads every record; a corrupt record is an error naming its position.
pub fn read_episodes(path: &Path) -> Result<Vec<SavedEpisode>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut out = Vec::new();
    let mut pos = 0usize;
    while pos < bytes.len() {
        let at = |msg: &str| {
            format!(
                "{}: record {} at byte {pos}: {msg}",
                path.display(),
                out.len()
            )
        };
        if bytes.len() - pos < 8 || &bytes[pos..pos + 8] != MAGIC {
            return Err(at("bad record header"));
        }
        let mut d = Dec::new(&bytes[pos + 8..], "episode file");
        let payload = d.bytes().map_err(|e| at(&e))?;
        let hash = d.u64().map_err(|e| at(&e))?;
        if hash_bytes(payload) != hash {
            return Err(at("checksum mismatch"));
        }
        out.push(SavedEpisode::decode(payload).map_err(|e| at(&e))?);
        pos += 8 + 8 + payload.len() + 8;
    }
    Ok(out)
}
