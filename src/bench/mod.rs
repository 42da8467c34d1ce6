//! `runner bench ...`: speed measurements, reported as ratios measured in one run.

pub mod agent;
pub mod baselines;
pub mod blas;
pub mod buffer;
pub mod env;
pub mod study;

use crate::rng::Rng;
use rand::Rng as _;
use std::time::Instant;
use tch::Tensor;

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

/// Seconds this thread has spent on a CPU, if the kernel reports it.
fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

/// Mean wall and CPU seconds per call.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    pub iters: u64,
    pub wall: f64,
    pub cpu: Option<f64>,
}

impl Timing {
    /// CPU time when measured, else wall time.
    pub fn best(&self) -> f64 {
        self.cpu.unwrap_or(self.wall)
    }

    /// In milliseconds with two decimals.
    pub fn show_ms(&self) -> String {
        match self.cpu {
            Some(c) => format!(
                "{:.2} ms wall, {:.2} ms CPU ({} runs)",
                1e3 * self.wall,
                1e3 * c,
                self.iters
            ),
            None => format!("{:.2} ms wall ({} runs)", 1e3 * self.wall, self.iters),
        }
    }

    /// In milliseconds, or microseconds below one.
    pub fn show(&self) -> String {
        let us = |s: f64| {
            if s >= 1e-3 {
                format!("{:.3} ms", 1e3 * s)
            } else {
                format!("{:.1} us", 1e6 * s)
            }
        };
        match self.cpu {
            Some(c) => format!(
                "{} wall, {} CPU ({} runs)",
                us(self.wall),
                us(c),
                self.iters
            ),
            None => format!("{} wall ({} runs)", us(self.wall), self.iters),
        }
    }
}

/// [`time_it`] with this thread's CPU time, per call.
pub fn measure(min_seconds: f64, min_iters: u64, f: impl FnMut()) -> Timing {
    let cpu0 = thread_cpu_seconds();
    let (iters, wall) = time_it(min_seconds, min_iters, f);
    let cpu = match (cpu0, thread_cpu_seconds()) {
        (Some(a), Some(b)) if b > a => Some((b - a) / iters as f64),
        _ => None,
    };
    Timing {
        iters,
        wall: wall / iters as f64,
        cpu,
    }
}

/// [`measure`] of a fallible call: the first error is returned once timing ends.
pub fn try_measure<T, E>(
    min_seconds: f64,
    min_iters: u64,
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<Timing, E> {
    let mut failed = None;
    let t = measure(min_seconds, min_iters, || {
        if let Err(e) = f() {
            failed.get_or_insert(e);
        }
    });
    match failed {
        Some(e) => Err(e),
        None => Ok(t),
    }
}

/// Uniform values in (-1, 1).
pub fn uniform_vec(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(-1.0f32..1.0)).collect()
}

/// The f32 product the learner benches compare against: 256x512 @ 512x4000, the paper's
/// location-head shape.
pub const PAPER_MATMUL: (usize, usize, usize) = (256, 512, 4000);

/// f32 FLOP/s of an (m x k) @ (k x n) product on uniform inputs, and its timing.
pub fn matmul_rate(
    rng: &mut Rng,
    (m, k, n): (usize, usize, usize),
    seconds: f64,
    min_iters: u64,
) -> (f64, Timing) {
    let a = Tensor::of_slice(&uniform_vec(rng, m * k)).reshape(&[m as i64, k as i64]);
    let b = Tensor::of_slice(&uniform_vec(rng, k * n)).reshape(&[k as i64, n as i64]);
    let _ = a.mm(&b);
    let t = measure(seconds, min_iters, || {
        let _ = a.mm(&b);
    });
    (2.0 * (m * k * n) as f64 / t.best(), t)
}
