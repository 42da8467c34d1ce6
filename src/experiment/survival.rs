//! Episodes to threshold as a time to event. The event: a seed's smoothed curve first reaches
//! the threshold; a seed that never does is censored at its last evaluated episode.
//! - Kaplan-Meier: S(t) = product over event times t_j <= t of (1 - d_j / n_j), with n_j the
//!   seeds still observed at t_j (a seed censored at t_j counts as at risk there) and d_j the
//!   events at t_j. Greenwood: Var S(t) = S(t)^2 sum d_j / (n_j (n_j - d_j)).
//! - Pointwise 95% interval on the log-log scale: S^exp(+-1.96 sigma), sigma = sqrt(Greenwood
//!   sum) / |ln S| (S = 0: [0, 0]).
//! - Median: the first event time with S <= 1/2 (decided in exact arithmetic). Its interval
//!   (Brookmeyer-Crowley, with the log-log band): from the first event time where the band's
//!   lower edge is <= 1/2 to the first where its upper edge is; either may not exist.
//! - Restricted mean: the area under S from 0 to tau (S held at its last value up to tau).
//! - Log-rank: (O - E)^2 / V over the pooled event times, chi-square with one degree of freedom.

use super::rliable::{percentile_sorted, Interval};
use super::stats::chi_square_1_sf;
use crate::rng::Rng;
use rand::Rng as _;

/// One seed: the episode it first reached the threshold, or the last one it was seen without.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Observation {
    pub episode: u64,
    pub reached: bool,
}

/// The Kaplan-Meier estimate from one event time on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub episode: u64,
    pub at_risk: usize,
    pub events: usize,
    /// S: the estimated fraction of seeds that have not reached the threshold yet.
    pub survival: f64,
    /// S exactly, numerator over denominator (None where u128 would overflow).
    pub exact: Option<(u128, u128)>,
    /// Greenwood's sum of d_j / (n_j (n_j - d_j)) up to here (infinite once S = 0).
    pub greenwood: f64,
}

fn gcd(a: u128, b: u128) -> u128 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// The Kaplan-Meier steps, one per distinct event time, in time order.
pub fn kaplan_meier(obs: &[Observation]) -> Vec<Step> {
    let mut times: Vec<u64> = obs
        .iter()
        .filter(|o| o.reached)
        .map(|o| o.episode)
        .collect();
    times.sort_unstable();
    times.dedup();
    let (mut survival, mut greenwood) = (1.0, 0.0);
    let mut exact = Some((1u128, 1u128));
    times
        .into_iter()
        .map(|t| {
            let at_risk = obs.iter().filter(|o| o.episode >= t).count();
            let events = obs.iter().filter(|o| o.reached && o.episode == t).count();
            let left = at_risk - events;
            survival *= left as f64 / at_risk as f64;
            greenwood += if left == 0 {
                f64::INFINITY
            } else {
                events as f64 / (at_risk * left) as f64
            };
            exact = exact.and_then(|(num, den)| {
                let (num, den) = (
                    num.checked_mul(left as u128)?,
                    den.checked_mul(at_risk as u128)?,
                );
                let g = gcd(num, den).max(1);
                Some((num / g, den / g))
            });
            Step {
                episode: t,
                at_risk,
                events,
                survival,
                exact,
                greenwood,
            }
        })
        .collect()
}

/// z for a two-sided 95% interval.
const Z95: f64 = 1.959_963_984_540_054;

/// The pointwise 95% log-log band (lower, upper) of S at a step.
pub fn band(step: &Step) -> (f64, f64) {
    let s = step.survival;
    if s <= 0.0 {
        return (0.0, 0.0);
    }
    let sigma = step.greenwood.sqrt() / s.ln().abs();
    (s.powf((Z95 * sigma).exp()), s.powf((-Z95 * sigma).exp()))
}

/// S <= 1/2, exactly where the exact value is known.
fn at_most_half(step: &Step) -> bool {
    match step.exact {
        Some((num, den)) => 2 * num <= den,
        None => step.survival <= 0.5,
    }
}

/// The median episodes to threshold and its interval; None where it does not exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Median {
    pub point: Option<u64>,
    pub lo: Option<u64>,
    pub hi: Option<u64>,
}

pub fn median(steps: &[Step]) -> Median {
    let first = |test: &dyn Fn(&Step) -> bool| steps.iter().find(|s| test(s)).map(|s| s.episode);
    Median {
        point: first(&at_most_half),
        lo: first(&|s: &Step| band(s).0 <= 0.5),
        hi: first(&|s: &Step| band(s).1 <= 0.5),
    }
}

/// The area under S from 0 to `tau`: the mean episodes to threshold restricted to `tau`.
pub fn restricted_mean(steps: &[Step], tau: u64) -> f64 {
    let (mut area, mut from, mut s) = (0.0, 0u64, 1.0);
    for step in steps.iter().take_while(|x| x.episode < tau) {
        area += s * (step.episode - from) as f64;
        (from, s) = (step.episode, step.survival);
    }
    area + s * tau.saturating_sub(from) as f64
}

fn restricted_mean_of(obs: &[Observation], tau: u64) -> f64 {
    restricted_mean(&kaplan_meier(obs), tau)
}

/// The seeds drawn with replacement.
fn resample(obs: &[Observation], rng: &mut Rng) -> Vec<Observation> {
    (0..obs.len())
        .map(|_| obs[rng.gen_range(0..obs.len())])
        .collect()
}

fn percentile_interval(point: f64, mut draws: Vec<f64>) -> Interval {
    draws.sort_by(f64::total_cmp);
    Interval {
        point,
        lo: percentile_sorted(&draws, 0.025),
        hi: percentile_sorted(&draws, 0.975),
    }
}

/// The restricted mean with a 95% bootstrap percentile interval (seeds resampled).
pub fn restricted_mean_interval(
    obs: &[Observation],
    tau: u64,
    resamples: usize,
    rng: &mut Rng,
) -> Interval {
    let draws = (0..resamples)
        .map(|_| restricted_mean_of(&resample(obs, rng), tau))
        .collect();
    percentile_interval(restricted_mean_of(obs, tau), draws)
}

/// Restricted mean of `x` over that of `y`, with a 95% bootstrap percentile interval (each
/// side's seeds resampled independently).
pub fn restricted_mean_ratio(
    x: &[Observation],
    y: &[Observation],
    tau: u64,
    resamples: usize,
    rng: &mut Rng,
) -> Interval {
    let ratio = |a: &[Observation], b: &[Observation]| {
        restricted_mean_of(a, tau) / restricted_mean_of(b, tau)
    };
    let draws = (0..resamples)
        .map(|_| {
            let a = resample(x, rng);
            ratio(&a, &resample(y, rng))
        })
        .collect();
    percentile_interval(ratio(x, y), draws)
}

/// The log-rank test of `x` against `y`: x's events, their expectation under equal hazards,
/// its variance, chi-square and p-value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRank {
    pub observed: f64,
    pub expected: f64,
    pub variance: f64,
    pub chi2: f64,
    pub p: f64,
}

/// None when the variance is 0 (no event time with seeds of both at risk).
pub fn log_rank(x: &[Observation], y: &[Observation]) -> Option<LogRank> {
    let all: Vec<Observation> = x.iter().chain(y).copied().collect();
    let count = |obs: &[Observation], t: u64| {
        let at_risk = obs.iter().filter(|o| o.episode >= t).count() as f64;
        let events = obs.iter().filter(|o| o.reached && o.episode == t).count() as f64;
        (at_risk, events)
    };
    let (mut observed, mut expected, mut variance) = (0.0, 0.0, 0.0);
    for step in kaplan_meier(&all) {
        let t = step.episode;
        let ((nx, dx), (ny, _)) = (count(x, t), count(y, t));
        let (n, d) = (nx + ny, step.events as f64);
        observed += dx;
        expected += d * nx / n;
        if n > 1.0 {
            variance += nx * ny * d * (n - d) / (n * n * (n - 1.0));
        }
    }
    (variance > 0.0).then(|| {
        let chi2 = (observed - expected).powi(2) / variance;
        LogRank {
            observed,
            expected,
            variance,
            chi2,
            p: chi_square_1_sf(chi2),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(xs: &[(u64, bool)]) -> Vec<Observation> {
        xs.iter()
            .map(|&(episode, reached)| Observation { episode, reached })
            .collect()
    }

    fn close(got: f64, want: f64, what: &str) {
        assert!(
            (got - want).abs() <= 1e-12 * want.abs().max(1.0),
            "{what}: {got} vs {want}"
        );
    }

    /// Ties (two events at 20), a censoring at an event time (20) and censorings after.
    fn tied() -> Vec<Observation> {
        obs(&[
            (20, true),
            (20, true),
            (20, false),
            (40, true),
            (60, false),
            (60, false),
            (80, true),
            (100, false),
        ])
    }

    #[test]
    fn kaplan_meier_matches_a_hand_computation_with_ties_and_censoring() {
        let km = kaplan_meier(&tied());
        // t = 20: all 8 at risk (the seed censored at 20 too), 2 events: S = 6/8 = 0.75,
        //   Greenwood 2 / (8 * 6) = 1/24.
        // t = 40: 5 at risk (40, 60, 60, 80, 100), 1 event: S = 0.75 * 4/5 = 0.6,
        //   Greenwood 1/24 + 1 / (5 * 4) = 11/120.
        // t = 80: 2 at risk (80, 100), 1 event: S = 0.6 * 1/2 = 0.3, Greenwood 11/120 + 1/2
        //   = 71/120.
        let want = [
            (20, 8, 2, 0.75, (3, 4), 1.0 / 24.0),
            (40, 5, 1, 0.6, (3, 5), 11.0 / 120.0),
            (80, 2, 1, 0.3, (3, 10), 71.0 / 120.0),
        ];
        assert_eq!(km.len(), want.len());
        for (step, (t, n, d, s, exact, g)) in km.iter().zip(want) {
            assert_eq!((step.episode, step.at_risk, step.events), (t, n, d));
            close(step.survival, s, "S");
            assert_eq!(step.exact, Some(exact), "exact S at {t}");
            close(step.greenwood, g, "Greenwood");
        }
        // No event: no step; everyone reaching at once: S = 0.
        assert!(kaplan_meier(&obs(&[(10, false), (20, false)])).is_empty());
        let all = kaplan_meier(&obs(&[(10, true), (10, true)]));
        assert_eq!((all[0].survival, all[0].exact), (0.0, Some((0, 1))));
        assert_eq!(band(&all[0]), (0.0, 0.0));
    }

    #[test]
    fn restricted_mean_is_the_area_under_the_steps() {
        let km = kaplan_meier(&tied());
        // 1 * 20 + 0.75 * (40 - 20) + 0.6 * (80 - 40) + 0.3 * (100 - 80) = 20 + 15 + 24 + 6.
        close(restricted_mean(&km, 100), 65.0, "tau 100");
        // Cut inside a step: 20 + 15 + 0.6 * (70 - 40) = 53; after the last time: held at 0.3.
        close(restricted_mean(&km, 70), 53.0, "tau 70");
        close(restricted_mean(&km, 120), 71.0, "tau 120");
        // Before the first event: S = 1 all the way.
        close(restricted_mean(&km, 10), 10.0, "tau 10");
        // Every seed reaching: the plain mean of min(episode, tau).
        let all = kaplan_meier(&obs(&[(10, true), (30, true), (50, true)]));
        close(
            restricted_mean(&all, 40),
            (10.0 + 30.0 + 40.0) / 3.0,
            "all reach",
        );
    }

    #[test]
    fn median_and_its_log_log_interval_match_a_hand_computation() {
        let m = median(&kaplan_meier(&tied()));
        // S = 0.75, 0.6, 0.3: first at or below 1/2 at 80.
        // Band at 20: sigma = sqrt(1/24) / |ln 0.75| = 0.204124 / 0.287682 = 0.709548; lower
        //   0.75^exp(1.96 * 0.709548) = 0.75^4.01777 = 0.3148 <= 0.5: the interval starts at 20.
        // Upper edges: at 20 0.75^exp(-1.390689) = 0.9309; at 40 sigma = sqrt(11/120) / 0.510826
        //   = 0.592697, 0.6^0.312959 = 0.8523; at 80 sigma = sqrt(71/120) / 1.203973 = 0.638884,
        //   0.3^0.285879 = 0.7088: never <= 0.5, no upper end.
        assert_eq!(
            m,
            Median {
                point: Some(80),
                lo: Some(20),
                hi: None
            }
        );
        // S exactly 1/2 is at the median: 4 seeds, events at 10 and 20, S = 3/4 then 1/2.
        let half = median(&kaplan_meier(&obs(&[
            (10, true),
            (20, true),
            (30, false),
            (30, false),
        ])));
        assert_eq!(half.point, Some(20));
        // Ten seeds, events at 10, 20, ..., 90, one censored at 100. S = 1 - k/10 after the
        //   k-th event; Greenwood after k events: sum_{i<k} 1 / ((10 - i)(9 - i)) = k / (10 (10 - k)).
        //   Median 50 (S = 1/2). Lower edge at 10 (S = 0.9, Greenwood 1/90, sigma = 0.105409 /
        //   0.105361 = 1.000462): 0.9^exp(1.960870) = 0.9^7.1055 = 0.4730 <= 0.5: the interval
        //   starts at 10. Upper edge at 70 (S = 0.3, Greenwood 7/30, sigma = 0.483046 / 1.203973
        //   = 0.401210): 0.3^exp(-0.786357) = 0.3^0.455501 = 0.5779; at 80 (S = 0.2, Greenwood
        //   8/20, sigma = 0.632456 / 1.609438 = 0.392967): 0.2^exp(-0.770201) = 0.2^0.462920 =
        //   0.4747 <= 0.5: the interval ends at 80.
        let ten: Vec<(u64, bool)> = (1..=9)
            .map(|k| (10 * k, true))
            .chain([(100, false)])
            .collect();
        let m = median(&kaplan_meier(&obs(&ten)));
        assert_eq!(
            m,
            Median {
                point: Some(50),
                lo: Some(10),
                hi: Some(80)
            }
        );
    }

    #[test]
    fn log_rank_matches_a_hand_computation() {
        let x = obs(&[(10, true), (20, true), (30, false)]);
        let y = obs(&[(20, true), (30, true), (40, true)]);
        // Event times 10, 20, 30, 40 (n_x, n_y, d, d_x): (3, 3, 1, 1), (2, 3, 2, 1),
        //   (1, 3 - 1 = 2, 1, 0) (x's seed censored at 30 is at risk at 30), (0, 1, 1, 0).
        // E_x = 1 * 3/6 + 2 * 2/5 + 1 * 1/3 + 0 = 49/30; O_x = 2; O - E = 11/30.
        // V = 3*3*1*5 / (36*5) + 2*3*2*3 / (25*4) + 1*2*1*2 / (9*2) + 0 = 1/4 + 9/25 + 2/9
        //   = 749/900. chi2 = (121/900) / (749/900) = 121/749.
        let r = log_rank(&x, &y).unwrap();
        close(r.observed, 2.0, "O");
        close(r.expected, 49.0 / 30.0, "E");
        close(r.variance, 749.0 / 900.0, "V");
        close(r.chi2, 121.0 / 749.0, "chi2");
        // p = erfc(sqrt(121 / 1498)) (Python: math.erfc(math.sqrt(121 / 1498))).
        close(r.p, 0.687_734_621_769_622_4, "p");
        // The test is symmetric; without events there is nothing to test.
        close(log_rank(&y, &x).unwrap().chi2, 121.0 / 749.0, "swapped");
        assert_eq!(log_rank(&obs(&[(10, false)]), &obs(&[(20, false)])), None);
    }

    #[test]
    fn bootstrap_intervals_are_seeded_and_degenerate_without_spread() {
        let same = obs(&[(30, true), (30, true), (30, true)]);
        let mut rng = crate::rng::stream(0, "test", 0);
        let i = restricted_mean_interval(&same, 50, 200, &mut rng);
        assert_eq!((i.point, i.lo, i.hi), (30.0, 30.0, 30.0));
        let r = restricted_mean_ratio(&same, &obs(&[(60, false); 2]), 60, 200, &mut rng);
        assert_eq!((r.point, r.lo, r.hi), (0.5, 0.5, 0.5));
        let draw = |seed| {
            let mut rng = crate::rng::stream(seed, "test", 0);
            restricted_mean_interval(&tied(), 100, 300, &mut rng)
        };
        assert_eq!(draw(1), draw(1));
        assert_ne!(draw(1), draw(2));
        let i = draw(1);
        assert!(i.lo < 65.0 && 65.0 < i.hi && i.point == 65.0, "{i:?}");
    }
}
