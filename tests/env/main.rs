//! The env floor's tests in one binary (one link of LibTorch instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod bench;
mod configs;
mod goal_copy;
mod her;
mod panda;
mod resets;
mod task_details;
mod tasks;
