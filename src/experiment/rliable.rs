//! Aggregate statistics over a runs x tasks score matrix, after Agarwal et al., "Deep RL at the
//! Edge of the Statistical Precipice" (NeurIPS 2021) and the definitions of their `rliable`
//! library:
//! - IQM: the 25% trimmed mean of all runs of all tasks pooled, trimmed as scipy's `trim_mean`
//!   does (sort, drop floor(n / 4) values at each end, average the rest).
//! - mean and median: of the per-task mean scores.
//! - optimality gap: gamma minus the pooled mean of min(score, gamma).
//! - probability of improvement P(X > Y): per task the Mann-Whitney U of X's runs against Y's
//!   over n_x * n_y (ties count half), averaged over tasks.
//! - performance profile at tau: per task the fraction of runs scoring strictly above tau,
//!   averaged over tasks.
//!
//! Intervals are stratified bootstrap percentile intervals: each resample draws every task's
//! runs with replacement from that task's runs (tasks stay fixed); the interval is the 2.5%
//! and 97.5% percentiles of the resampled statistic, interpolated linearly between order
//! statistics (numpy's default percentile). Tasks may hold different numbers of runs (a partial
//! sweep); a task with no runs must be left out by the caller.

use crate::rng::Rng;
use rand::Rng as _;

/// Scores per task: `tasks[t]` holds one score per run of task t.
pub type Tasks = [Vec<f64>];

/// A point estimate and its 95% bootstrap percentile interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub point: f64,
    pub lo: f64,
    pub hi: f64,
}

fn pooled(tasks: &Tasks) -> Vec<f64> {
    tasks.iter().flatten().copied().collect()
}

fn mean_of(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

fn sorted(mut xs: Vec<f64>) -> Vec<f64> {
    xs.sort_by(f64::total_cmp);
    xs
}

/// The 25% trimmed mean of `xs` (NaN for none).
pub fn trimmed_mean_25(xs: &[f64]) -> f64 {
    let s = sorted(xs.to_vec());
    let cut = s.len() / 4;
    mean_of(&s[cut..s.len() - cut])
}

pub fn iqm(tasks: &Tasks) -> f64 {
    trimmed_mean_25(&pooled(tasks))
}

fn task_means(tasks: &Tasks) -> Vec<f64> {
    tasks.iter().map(|t| mean_of(t)).collect()
}

pub fn mean(tasks: &Tasks) -> f64 {
    mean_of(&task_means(tasks))
}

/// The median of `xs`: the middle value, or the mean of the two middle values.
pub fn median_of(xs: &[f64]) -> f64 {
    let s = sorted(xs.to_vec());
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

pub fn median(tasks: &Tasks) -> f64 {
    median_of(&task_means(tasks))
}

pub fn optimality_gap(tasks: &Tasks, gamma: f64) -> f64 {
    let clipped: Vec<f64> = pooled(tasks).iter().map(|x| x.min(gamma)).collect();
    gamma - mean_of(&clipped)
}

/// P(X > Y) on one task: pairs where x beats y, ties counting half, over all pairs.
pub fn prob_greater(x: &[f64], y: &[f64]) -> f64 {
    let mut wins = 0.0;
    for a in x {
        for b in y {
            if a > b {
                wins += 1.0;
            } else if a == b {
                wins += 0.5;
            }
        }
    }
    wins / (x.len() * y.len()) as f64
}

/// The average over tasks of [`prob_greater`]; `x[t]` and `y[t]` are the same task.
pub fn probability_of_improvement(x: &Tasks, y: &Tasks) -> f64 {
    assert_eq!(x.len(), y.len(), "both sides need the same tasks");
    let per: Vec<f64> = x.iter().zip(y).map(|(a, b)| prob_greater(a, b)).collect();
    mean_of(&per)
}

/// The performance profile at each tau.
pub fn profile(tasks: &Tasks, taus: &[f64]) -> Vec<f64> {
    taus.iter()
        .map(|&tau| {
            let per: Vec<f64> = tasks
                .iter()
                .map(|t| t.iter().filter(|&&x| x > tau).count() as f64 / t.len() as f64)
                .collect();
            mean_of(&per)
        })
        .collect()
}

/// tau = 0, 0.01, ..., 1.
pub fn default_taus() -> Vec<f64> {
    (0..=100).map(|i| i as f64 / 100.0).collect()
}

/// The q-quantile (0..=1) of sorted values, linear between order statistics.
pub fn percentile_sorted(s: &[f64], q: f64) -> f64 {
    if s.is_empty() {
        return f64::NAN;
    }
    let pos = q * (s.len() - 1) as f64;
    let i = pos.floor() as usize;
    let frac = pos - i as f64;
    if i + 1 < s.len() {
        s[i] + frac * (s[i + 1] - s[i])
    } else {
        s[i]
    }
}

/// Each task's runs drawn with replacement from that task's runs.
fn resample(tasks: &Tasks, rng: &mut Rng) -> Vec<Vec<f64>> {
    tasks
        .iter()
        .map(|t| (0..t.len()).map(|_| t[rng.gen_range(0..t.len())]).collect())
        .collect()
}

fn intervals(points: Vec<f64>, draws: Vec<Vec<f64>>) -> Vec<Interval> {
    points
        .into_iter()
        .enumerate()
        .map(|(k, point)| {
            let s = sorted(draws.iter().map(|d| d[k]).collect());
            Interval {
                point,
                lo: percentile_sorted(&s, 0.025),
                hi: percentile_sorted(&s, 0.975),
            }
        })
        .collect()
}

/// Point estimates of the vector-valued `stat` with stratified bootstrap intervals from
/// `resamples` resamples (0 resamples: intervals are NaN).
pub fn bootstrap(
    tasks: &Tasks,
    resamples: usize,
    rng: &mut Rng,
    stat: impl Fn(&Tasks) -> Vec<f64>,
) -> Vec<Interval> {
    let points = stat(tasks);
    let draws: Vec<Vec<f64>> = (0..resamples)
        .map(|_| stat(&resample(tasks, rng)))
        .collect();
    intervals(points, draws)
}

/// As [`bootstrap`] for a statistic of two score sets, each resampled within each task
/// independently of the other.
pub fn bootstrap_pair(
    x: &Tasks,
    y: &Tasks,
    resamples: usize,
    rng: &mut Rng,
    stat: impl Fn(&Tasks, &Tasks) -> f64,
) -> Interval {
    let point = stat(x, y);
    let draws: Vec<Vec<f64>> = (0..resamples)
        .map(|_| {
            let (a, b) = (resample(x, rng), resample(y, rng));
            vec![stat(&a, &b)]
        })
        .collect();
    intervals(vec![point], draws)[0]
}

/// The four aggregates in this order: IQM, mean, median, optimality gap (gamma = 1).
pub const AGGREGATES: [&str; 4] = ["iqm", "mean", "median", "optimality_gap"];

pub fn aggregates(tasks: &Tasks) -> Vec<f64> {
    vec![
        iqm(tasks),
        mean(tasks),
        median(tasks),
        optimality_gap(tasks, 1.0),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_interpolates_like_numpy() {
        let s = [1.0, 2.0, 4.0, 8.0];
        // numpy.percentile([1, 2, 4, 8], 25) = 1.75, 97.5 -> 4 + 0.925 * 4 = 7.7
        assert_eq!(percentile_sorted(&s, 0.25), 1.75);
        assert!((percentile_sorted(&s, 0.975) - 7.7).abs() < 1e-12);
        assert_eq!(percentile_sorted(&s, 1.0), 8.0);
    }
}
