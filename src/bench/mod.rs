//! `runner bench ...`: speed measurements, reported as ratios measured in one run.

pub mod agent;
pub mod baselines;
pub mod buffer;
pub mod env;

use std::time::Instant;

/// Runs `f` repeatedly for at least `min_seconds` (and at least `min_iters` times);
/// returns (iterations, seconds).
pub fn time_it(min_seconds: f64, min_iters: u64, mut f: impl FnMut()) -> (u64, f64) {
    let start = Instant::now();
    let mut n = 0u64;
    while n < min_iters || start.elapsed().as_secs_f64() < min_seconds {
        f();
        n += 1;
    }
    (n, start.elapsed().as_secs_f64())
}
