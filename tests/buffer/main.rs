//! The replay buffer's tests in one binary (one link of LibTorch instead of one per file).

#[path = "../buffer_support/mod.rs"]
mod buffer_support;

mod bench;
mod parity_switches;
mod sampling;
mod storage;
mod tree;
