//! Saving and restoring a learner: its state beside the tensors, checked against the
//! architecture it was written for, its named networks and its optimizers.

use super::nn::optim::Adam;
use crate::store::checkpoint::{Checkpoint, CheckpointError};
use serde::{de::DeserializeOwned, Serialize};
use tch::Tensor;

/// Writes `<prefix>/learner` (the state beside the tensors) and `<prefix>/networks`; the
/// learner writes its optimizers after them.
pub fn save_learner<S: Serialize>(
    ck: &mut Checkpoint,
    prefix: &str,
    state: &S,
    networks: &[(String, Tensor)],
) {
    ck.put_json(&format!("{prefix}/learner"), state);
    ck.put_tensors(&format!("{prefix}/networks"), networks);
}

/// The architecture a saved state must have: ours, and how a saved state describes its own.
/// A mismatch reads "written for {label}{theirs}, this learner is {ours}".
pub struct Arch<'a, F> {
    pub label: &'a str,
    pub ours: String,
    pub of_saved: F,
}

impl<F> Arch<'_, F> {
    /// Fails unless the saved state in `section` has our architecture.
    fn check<S>(&self, section: &str, saved: &S) -> Result<(), CheckpointError>
    where
        F: Fn(&S) -> String,
    {
        let theirs = (self.of_saved)(saved);
        if theirs == self.ours {
            Ok(())
        } else {
            Err(arch_mismatch(
                section,
                format!("{}{theirs}", self.label),
                self.ours.clone(),
            ))
        }
    }
}

/// Restores what [`save_learner`] wrote into `networks` and returns the saved state. The state
/// must have our architecture, the tensors must fit, and `load_optimizers` runs before any
/// tensor is copied: on error nothing has changed (optimizers that fail leave themselves
/// unchanged).
pub fn load_learner<S: DeserializeOwned>(
    ck: &Checkpoint,
    prefix: &str,
    arch: Arch<impl Fn(&S) -> String>,
    networks: &mut [(String, Tensor)],
    load_optimizers: impl FnOnce(&Checkpoint) -> Result<(), CheckpointError>,
) -> Result<S, CheckpointError> {
    let saved = read_state(ck, &format!("{prefix}/learner"), arch)?;
    let tensors = read_networks(ck, &format!("{prefix}/networks"), networks)?;
    load_optimizers(ck)?;
    copy_saved(networks, &tensors);
    Ok(saved)
}

/// Reads a saved state from `section` and checks that it was written for our architecture.
pub fn read_state<S: DeserializeOwned>(
    ck: &Checkpoint,
    section: &str,
    arch: Arch<impl Fn(&S) -> String>,
) -> Result<S, CheckpointError> {
    let saved: S = ck.get_json(section)?;
    arch.check(section, &saved)?;
    Ok(saved)
}

/// Reads the tensors of `section`, checked against ours.
pub fn read_networks(
    ck: &Checkpoint,
    section: &str,
    ours: &[(String, Tensor)],
) -> Result<Vec<(String, Tensor)>, CheckpointError> {
    let tensors = ck.get_tensors(section)?;
    check_saved(section, ours, &tensors)?;
    Ok(tensors)
}

/// Checks saved tensors against ours (same names, same shapes, same count).
pub fn check_saved(
    section: &str,
    ours: &[(String, Tensor)],
    saved: &[(String, Tensor)],
) -> Result<(), CheckpointError> {
    let err = |reason: String| CheckpointError::Section {
        section: section.to_string(),
        reason,
    };
    if saved.len() != ours.len() {
        return Err(err(format!(
            "{} tensors, expected {}",
            saved.len(),
            ours.len()
        )));
    }
    for ((name, t), (sname, s)) in ours.iter().zip(saved) {
        if name != sname || t.size() != s.size() {
            return Err(err(format!(
                "found {sname} {:?} where {name} {:?} was expected",
                s.size(),
                t.size()
            )));
        }
    }
    Ok(())
}

/// Copies checked saved tensors into ours.
pub fn copy_saved(ours: &mut [(String, Tensor)], saved: &[(String, Tensor)]) {
    tch::no_grad(|| {
        for ((_, t), (_, s)) in ours.iter_mut().zip(saved) {
            t.copy_(s);
        }
    });
}

/// The error of a checkpoint written for another architecture.
pub fn arch_mismatch(section: &str, theirs: String, ours: String) -> CheckpointError {
    CheckpointError::Section {
        section: section.to_string(),
        reason: format!("written for {theirs}, this learner is {ours}"),
    }
}

/// Loads several optimizers from `ck`; if any fails, every one is put back as it was.
pub fn load_optimizers(
    ck: &Checkpoint,
    optimizers: &mut [(&mut Adam, String)],
) -> Result<(), CheckpointError> {
    let mut backup = Checkpoint::new();
    for (i, (opt, _)) in optimizers.iter().enumerate() {
        opt.save(&mut backup, &format!("{i}"));
    }
    let mut result = Ok(());
    for (opt, name) in optimizers.iter_mut() {
        result = opt.load(ck, name);
        if result.is_err() {
            break;
        }
    }
    if result.is_err() {
        for (i, (opt, _)) in optimizers.iter_mut().enumerate() {
            opt.load(&backup, &format!("{i}"))
                .expect("an optimizer reloads its own state");
        }
    }
    result
}
