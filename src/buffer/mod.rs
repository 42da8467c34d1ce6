//! Transition storage, uniform and prioritized sampling, hindsight relabelling.

pub mod batch;

pub use batch::Batch;
