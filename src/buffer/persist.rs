//! Saving a buffer into a checkpoint section and restoring it exactly: rows, episodes, the open
//! episode, priorities (the trees are rebuilt from their leaves, which reproduces every inner
//! sum bit for bit), the beta progress and the generator state.

use super::storage::{Episode, OpenEpisode, PerState, ReplayBuffer};
use super::tree::PriorityTree;
use super::{BufferConfig, Dims};
use crate::env::GoalSpace;
use crate::rng::Rng;
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use crate::store::codec::{Dec, DecResult, Enc};
use std::collections::VecDeque;

const FORMAT: &str = "panda-rl replay buffer v1";

impl ReplayBuffer {
    /// Stores everything the buffer holds in section `name` of `ck`.
    pub fn save(&self, ck: &mut Checkpoint, name: &str) {
        let d = self.dims;
        let filled = (self.written.min(self.cap as u64)) as usize;
        let mut e = Enc::new();
        e.str(FORMAT)
            .str(&serde_json::to_string(&self.cfg).expect("config serialises"))
            .u64(d.obs as u64)
            .u64(d.goal as u64)
            .u64(d.action as u64)
            .u64(self.goal_space.dim as u64)
            .f64(self.goal_space.eps)
            .u64(self.written)
            .f32s(&self.obs[..filled * d.obs])
            .f32s(&self.achieved[..filled * d.goal])
            .f32s(&self.action[..filled * d.action]);
        e.u64(self.episodes.len() as u64);
        for ep in &self.episodes {
            e.u64(ep.start)
                .u64(ep.len)
                .u64(ep.before)
                .bool(ep.terminated)
                .bool(ep.truncated);
        }
        let (a, b) = self.desired.as_slices();
        e.f32s(&[a, b].concat());
        e.bool(self.open.is_some());
        if let Some(o) = &self.open {
            e.u64(o.start)
                .u64(o.len)
                .f32s(&o.desired)
                .bool(o.terminated)
                .bool(o.truncated);
        }
        e.u64(self.completed_transitions).u64(self.progress);
        e.bool(self.per.is_some());
        if let Some(p) = &self.per {
            e.f64(p.max_priority).f64s(p.tree.leaves());
        }
        e.bytes(&serde_json::to_vec(&self.rng).expect("rng serialises"));
        ck.put(name, e.finish());
    }

    /// Rebuilds a buffer from section `name`.
    pub fn restore(ck: &Checkpoint, name: &str) -> Result<ReplayBuffer, CheckpointError> {
        let bytes = ck.get(name)?;
        let what = format!("checkpoint section '{name}'");
        decode(bytes, &what).map_err(|reason| CheckpointError::Section {
            section: name.to_string(),
            reason,
        })
    }

    /// Replaces this buffer with the one in section `name`, which must have been saved with the
    /// same configuration, sizes and goal space.
    pub fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        let saved = ReplayBuffer::restore(ck, name)?;
        let mismatch = |what: &str, saved: String, ours: String| CheckpointError::Section {
            section: name.to_string(),
            reason: format!("saved buffer {what} {saved} differs from this run's {ours}"),
        };
        if saved.cfg != self.cfg {
            return Err(mismatch(
                "config",
                serde_json::to_string(&saved.cfg).unwrap_or_default(),
                serde_json::to_string(&self.cfg).unwrap_or_default(),
            ));
        }
        if saved.dims != self.dims {
            return Err(mismatch(
                "sizes",
                format!("{:?}", saved.dims),
                format!("{:?}", self.dims),
            ));
        }
        // The reward's two values are not stored (checkpoints keep their format): they come
        // from the run spec, which a resume checks.
        let mut saved = saved;
        saved.goal_space.reward = self.goal_space.reward;
        if saved.goal_space != self.goal_space {
            return Err(mismatch(
                "goal space",
                format!("{:?}", saved.goal_space),
                format!("{:?}", self.goal_space),
            ));
        }
        *self = saved;
        Ok(())
    }
}

fn corrupt(what: &str, msg: impl std::fmt::Display) -> String {
    format!("{what} is corrupt: {msg}")
}

fn decode(bytes: &[u8], what: &str) -> DecResult<ReplayBuffer> {
    let mut d = Dec::new(bytes, what);
    let mut buf = decode_header(&mut d, what)?;
    let dims = buf.dims;
    buf.written = d.u64()?;
    let filled = buf.written.min(buf.cap as u64) as usize;
    for (dst, width, field) in [
        (&mut buf.obs, dims.obs, "observations"),
        (&mut buf.achieved, dims.goal, "achieved goals"),
        (&mut buf.action, dims.action, "actions"),
    ] {
        let v = d.f32s()?;
        if v.len() != filled * width {
            return Err(corrupt(
                what,
                format!("{} {field} for {filled} rows of {width}", v.len()),
            ));
        }
        dst[..v.len()].copy_from_slice(&v);
    }
    let (episodes, desired) = decode_episodes(&mut d, dims, what)?;
    buf.open = decode_open_episode(&mut d, dims, what)?;
    buf.completed_transitions = d.u64()?;
    buf.progress = d.u64()?;
    decode_priorities(&mut d, &mut buf, what)?;
    buf.rng = serde_json::from_slice(d.bytes()?).map_err(|e| corrupt(what, format!("rng: {e}")))?;
    d.finish()?;
    check_episodes(&episodes, &buf, what)?;
    buf.episodes = episodes;
    buf.desired = desired.into();
    Ok(buf)
}

/// The format tag, config and sizes, as an empty buffer (its generator is replaced later).
fn decode_header(d: &mut Dec<'_>, what: &str) -> DecResult<ReplayBuffer> {
    let format = d.str()?;
    if format != FORMAT {
        return Err(format!("{what} is not a replay buffer ({format:?})"));
    }
    let cfg: BufferConfig =
        serde_json::from_str(&d.str()?).map_err(|e| corrupt(what, format!("config: {e}")))?;
    let dims = Dims {
        obs: d.u64()? as usize,
        goal: d.u64()? as usize,
        action: d.u64()? as usize,
    };
    let goal_space = GoalSpace::new(d.u64()? as usize, d.f64()?);
    // A fresh buffer checks the config and sizes.
    ReplayBuffer::new(
        cfg,
        dims,
        goal_space,
        <Rng as rand::SeedableRng>::seed_from_u64(0),
    )
    .map_err(|e| corrupt(what, e))
}

/// The completed episodes and their desired goals.
fn decode_episodes(
    d: &mut Dec<'_>,
    dims: Dims,
    what: &str,
) -> DecResult<(VecDeque<Episode>, Vec<f32>)> {
    let n_episodes = d.u64()?;
    let mut episodes = VecDeque::new();
    for _ in 0..n_episodes {
        episodes.push_back(Episode {
            start: d.u64()?,
            len: d.u64()?,
            before: d.u64()?,
            terminated: d.bool()?,
            truncated: d.bool()?,
        });
    }
    let desired = d.f32s()?;
    if desired.len() as u64 != n_episodes * dims.goal as u64 {
        return Err(corrupt(
            what,
            format!(
                "{} desired-goal values for {n_episodes} episodes",
                desired.len()
            ),
        ));
    }
    Ok((episodes, desired))
}

fn decode_open_episode(d: &mut Dec<'_>, dims: Dims, what: &str) -> DecResult<Option<OpenEpisode>> {
    if !d.bool()? {
        return Ok(None);
    }
    let o = OpenEpisode {
        start: d.u64()?,
        len: d.u64()?,
        desired: d.f32s()?,
        terminated: d.bool()?,
        truncated: d.bool()?,
    };
    if o.desired.len() != dims.goal {
        return Err(corrupt(what, "open episode goal has the wrong size"));
    }
    Ok(Some(o))
}

/// PER's priorities, present exactly when the config has a per section.
fn decode_priorities(d: &mut Dec<'_>, buf: &mut ReplayBuffer, what: &str) -> DecResult<()> {
    let has_per = d.bool()?;
    if has_per != buf.cfg.per.is_some() {
        return Err(corrupt(
            what,
            "priorities do not match the config's per section",
        ));
    }
    if has_per {
        let max_priority = d.f64()?;
        let leaves = d.f64s()?;
        if leaves.len() != buf.cap {
            return Err(corrupt(
                what,
                format!("{} priorities for capacity {}", leaves.len(), buf.cap),
            ));
        }
        if leaves.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || !max_priority.is_finite() {
            return Err(corrupt(what, "a priority is negative or not finite"));
        }
        buf.per = Some(PerState {
            tree: PriorityTree::from_leaves(&leaves),
            max_priority,
        });
    }
    Ok(())
}

/// Episodes must be contiguous, in order and inside the rows still held.
fn check_episodes(episodes: &VecDeque<Episode>, buf: &ReplayBuffer, what: &str) -> DecResult<()> {
    let oldest_row = buf.written.saturating_sub(buf.cap as u64);
    let mut next_row = None;
    let mut next_before = None;
    for (i, e) in episodes.iter().enumerate() {
        let ok = e.len >= 1
            && e.start >= oldest_row
            && next_row.is_none_or(|r| e.start == r)
            && next_before.is_none_or(|b| e.before == b)
            && e.start + e.len < buf.written;
        if !ok {
            return Err(corrupt(what, format!("episode {i} is inconsistent")));
        }
        next_row = Some(e.start + e.len + 1);
        next_before = Some(e.before + e.len);
    }
    if let Some(b) = next_before {
        if b != buf.completed_transitions {
            return Err(corrupt(what, "episode counts are inconsistent"));
        }
    }
    let end = match &buf.open {
        Some(o) if o.start + o.len + 1 != buf.written || o.len == 0 => {
            return Err(corrupt(what, "the open episode is inconsistent"));
        }
        Some(o) => o.start,
        None => buf.written,
    };
    if next_row.is_some_and(|r| r != end) {
        return Err(corrupt(
            what,
            "episodes do not end where the next one starts",
        ));
    }
    Ok(())
}
