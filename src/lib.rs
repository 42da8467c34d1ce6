//! panda-rl: an experiment runner for value-based vs actor-critic RL on Franka Panda tasks.

pub mod agent;
pub mod bench;
pub mod buffer;
pub mod codec;
pub mod env;
pub mod experiment;
pub mod mujoco;
pub mod rng;
pub mod system;
