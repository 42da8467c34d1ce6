//! panda-rl: an experiment runner for value-based vs actor-critic RL on Franka Panda tasks.
//!
//! `unsafe` is allowed in two modules only: `mujoco` (the FFI) and `agent::simd` (the
//! kernel's `#[target_feature]` code, and the checked slices of tensor memory its fused
//! RMSprop step runs over); each allows it itself, and every `unsafe` block says why it is
//! sound in a `SAFETY:` comment (clippy checks).
#![deny(unsafe_code)]
#![warn(clippy::undocumented_unsafe_blocks)]

pub mod agent;
pub mod bench;
pub mod buffer;
pub mod cli;
pub mod env;
pub mod experiment;
pub mod mujoco;
pub mod rng;
pub mod store;
pub mod system;
