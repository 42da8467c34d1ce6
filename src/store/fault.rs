//! Kill points for crash tests: `PANDA_RL_KILL_AT=<point>:<n>` makes the process SIGKILL
//! itself the n-th time (from 1) it passes `point`, so a test can crash a run at an exact
//! moment: in its first checkpoint interval, inside an evaluation, between a checkpoint's
//! temporary write and its rename, or halfway through an append. Unset, every point is one
//! load of a cached `None`.
//!
//! Points: `train_step` (after each training env step), `eval_episode` (after each evaluation
//! episode), `checkpoint_written` (temporary checkpoint synced, not yet renamed),
//! `checkpoint_renamed` (renamed, the folder not yet told), and `append:<file name>` (half of a
//! record written to `train.csv`, `eval.csv` or `episodes.bin`: a torn append).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

pub const KILL_AT_VAR: &str = "PANDA_RL_KILL_AT";

struct Plan {
    point: String,
    at: u64,
    seen: AtomicU64,
}

fn plan() -> Option<&'static Plan> {
    static PLAN: OnceLock<Option<Plan>> = OnceLock::new();
    PLAN.get_or_init(|| parse(&std::env::var(KILL_AT_VAR).ok()?))
        .as_ref()
}

fn parse(text: &str) -> Option<Plan> {
    let (point, n) = text.rsplit_once(':')?;
    let at = n.trim().parse().ok().filter(|&n| n > 0)?;
    Some(Plan {
        point: point.trim().to_string(),
        at,
        seen: AtomicU64::new(0),
    })
}

/// Whether this pass of `point` is the planned one.
fn due(point: &str) -> bool {
    plan().is_some_and(|p| p.point == point && p.seen.fetch_add(1, Ordering::SeqCst) + 1 == p.at)
}

fn die() -> ! {
    let _ = nix::sys::signal::raise(nix::sys::signal::Signal::SIGKILL);
    std::process::abort()
}

/// SIGKILLs this process if this pass of `point` is the planned one.
pub fn point(point: &str) {
    if due(point) {
        die();
    }
}

/// For an append of `bytes` to `path`: if this append is the planned one, writes its first half
/// with `write` and dies.
pub fn torn_append(path: &std::path::Path, bytes: &[u8], write: impl FnOnce(&[u8])) {
    let name = || path.file_name().unwrap_or_default().to_string_lossy();
    if plan().is_some() && due(&format!("append:{}", name())) {
        write(&bytes[..bytes.len() / 2]);
        die();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_parse_and_count_from_one() {
        let p = parse("append:train.csv:3").unwrap();
        assert_eq!((p.point.as_str(), p.at), ("append:train.csv", 3));
        assert!(parse("eval_episode").is_none());
        assert!(parse("eval_episode:0").is_none());
        assert!(parse("eval_episode:x").is_none());
    }
}
