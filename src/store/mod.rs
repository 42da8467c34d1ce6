//! The storage floor: what panda-rl writes to disk and how, below everything that decides what
//! to write. It imports nothing above it (only `mujoco` types and the standard crates).
//!
//! - [`codec`]: the little-endian binary encoding of checkpoints and saved episodes.
//! - [`checkpoint`]: the checkpoint file (named sections, checksummed).
//! - [`files`]: atomic writes, whole appends, cut-backs, existence checks.
//! - [`fault`]: kill points for crash tests (`PANDA_RL_KILL_AT`).
//! - [`csv`]: the append-only CSV logs (`train.csv`, `eval.csv`) and their reader.
//! - [`episodes`]: the saved-episode file (`episodes.bin`).
//! - [`lock`]: the run folder's lock (`train.lock`).
//! - [`fs_caps`]: what the run folder needs from its filesystem, checked when the lock is taken.
//! - [`tensorboard`]: TensorBoard event files (`tb/`), written as the run goes.
//! - [`run_folder`]: the run-folder contract: file names, `status.json`, `versions.json`.

pub mod checkpoint;
pub mod codec;
pub mod csv;
pub mod episodes;
pub mod fault;
pub mod files;
pub mod fs_caps;
pub mod lock;
pub mod run_folder;
pub mod tensorboard;
