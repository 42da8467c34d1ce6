//! The house's rules, read from the source.

mod layers;
