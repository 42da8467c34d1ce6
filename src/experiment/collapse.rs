//! The collapse warning: the training loss averaged over 50-episode blocks (as `runner report`'s
//! loss.png and results/sensitivity/collapse_table.py, blocks before episode 200 skipped) and
//! the greedy success smoothed as the report smooths it. A run is flagged at the end of the
//! first block whose loss is more than `factor` times the lowest block so far while its
//! smoothed success is at least `high`. The same code runs live and over finished runs
//! (`runner collapse-check`).

pub use crate::store::run_folder::CollapseWarning as Warning;

/// Episodes per loss block.
pub const BLOCK: u64 = 50;
/// Blocks skipped at the start (the loss falls fast while learning starts).
pub const SKIP_BLOCKS: u64 = 4;
/// Evaluations in the trailing mean of the success (the report's default window).
pub const WINDOW: usize = 5;
/// Smoothed success that counts as high (the report's default threshold).
pub const HIGH: f64 = 0.8;

/// What a raised warning says, for displays and logs.
pub fn describe(w: &Warning) -> String {
    format!(
        "collapse warning: the training loss of episodes {}-{} is x{:.1} its lowest \
         {BLOCK}-episode block while the success is high",
        w.episode + 1 - BLOCK,
        w.episode,
        w.ratio
    )
}

#[derive(Debug, Clone, PartialEq)]
pub struct CollapseWatch {
    factor: f64,
    block: Option<(u64, f64, u64)>,
    lowest: Option<f64>,
    /// The last closed block's loss over the lowest block so far.
    pub ratio: Option<f64>,
    evals: Vec<f64>,
    pub warning: Option<Warning>,
}

impl CollapseWatch {
    pub fn new(factor: f64) -> Self {
        CollapseWatch {
            factor,
            block: None,
            lowest: None,
            ratio: None,
            evals: Vec::new(),
            warning: None,
        }
    }

    /// The trailing mean of the last [`WINDOW`] evaluations' success (None before any).
    pub fn smoothed_success(&self) -> Option<f64> {
        let tail = &self.evals[self.evals.len().saturating_sub(WINDOW)..];
        (!tail.is_empty()).then(|| tail.iter().sum::<f64>() / tail.len() as f64)
    }

    /// An evaluation's success rate (call after [`CollapseWatch::train`] of its episode).
    pub fn eval(&mut self, success_rate: f64) {
        self.evals.push(success_rate);
    }

    /// A training episode's mean loss (NaN: none); closes the block at its last episode.
    /// Returns a warning raised now.
    pub fn train(&mut self, episode: u64, loss: f64) -> Option<Warning> {
        let index = episode.saturating_sub(1) / BLOCK;
        if loss.is_finite() {
            match &mut self.block {
                Some((i, sum, n)) if *i == index => {
                    *sum += loss;
                    *n += 1;
                }
                _ => self.block = Some((index, loss, 1)),
            }
        }
        if !episode.is_multiple_of(BLOCK) {
            return None;
        }
        let (i, sum, n) = self.block.take()?;
        if i != index || i < SKIP_BLOCKS {
            return None;
        }
        let mean = sum / n as f64;
        let lowest = self.lowest.map_or(mean, |l| l.min(mean));
        self.lowest = Some(lowest);
        let ratio = mean / lowest;
        self.ratio = Some(ratio);
        let high = self.smoothed_success().is_some_and(|s| s >= HIGH);
        if self.warning.is_none() && ratio > self.factor && high {
            self.warning = Some(Warning { episode, ratio });
            return self.warning;
        }
        None
    }
}

/// Runs the watch over a finished run's rows: train (episode, mean loss) and eval (episode,
/// success rate), in the order the run wrote them.
pub fn replay(factor: f64, train: &[(u64, f64)], evals: &[(u64, f64)]) -> CollapseWatch {
    let mut w = CollapseWatch::new(factor);
    let mut e = evals.iter().peekable();
    for &(episode, loss) in train {
        w.train(episode, loss);
        while let Some(&&(at, s)) = e.peek() {
            if at > episode {
                break;
            }
            w.eval(s);
            e.next();
        }
    }
    w
}

/// What happened to a finished run, by results/sensitivity/collapse_table.py's definitions,
/// and when the warning was raised.
#[derive(Debug, Clone, PartialEq)]
pub struct RunCheck {
    /// The largest fall of the smoothed success below an earlier peak.
    pub fall: f64,
    /// The last evaluation up to the fall's low where the smoothed success stood within 0.05 of
    /// the peak: where the success left its peak.
    pub left_peak: Option<u64>,
    pub warning: Option<Warning>,
}

/// A fall of more than this is a collapse (collapse_table.py, check_claims.py).
pub const COLLAPSE_FALL: f64 = 0.5;

impl RunCheck {
    pub fn collapsed(&self) -> bool {
        self.fall > COLLAPSE_FALL
    }
    /// Episodes from the warning to the success leaving its peak (negative: after).
    pub fn lead(&self) -> Option<i64> {
        Some(self.left_peak? as i64 - self.warning?.episode as i64)
    }
}

/// Checks one run's rows (see [`replay`]) with `factor`.
pub fn check(factor: f64, train: &[(u64, f64)], evals: &[(u64, f64)]) -> RunCheck {
    let mut smooth = Vec::new();
    let mut w = CollapseWatch::new(factor);
    for &(episode, s) in evals {
        w.eval(s);
        smooth.push((episode, w.smoothed_success().unwrap_or(s)));
    }
    let (mut peak, mut best) = (f64::NEG_INFINITY, (0.0, f64::NAN, 0u64));
    for &(e, s) in &smooth {
        peak = peak.max(s);
        if peak - s > best.0 {
            best = (peak - s, peak, e);
        }
    }
    let (fall, top, low_at) = best;
    let left_peak = smooth
        .iter()
        .take_while(|(e, _)| *e <= low_at)
        .filter(|(_, s)| *s >= top - 0.05 - 1e-9)
        .map(|(e, _)| *e)
        .last();
    RunCheck {
        fall,
        left_peak: (fall > 0.0).then_some(left_peak).flatten(),
        warning: replay(factor, train, evals).warning,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_the_first_block_above_the_factor_while_success_is_high() {
        // Loss 1.0 per episode through episode 300, then 3.0; success 1.0 from episode 250.
        let train: Vec<(u64, f64)> = (1..=500)
            .map(|e| (e, if e <= 300 { 1.0 } else { 3.0 }))
            .collect();
        let evals: Vec<(u64, f64)> = (1..=50)
            .map(|i| (i * 10, if i >= 25 { 1.0 } else { 0.0 }))
            .collect();
        let w = replay(2.0, &train, &evals);
        assert_eq!(
            w.warning,
            Some(Warning {
                episode: 350,
                ratio: 3.0
            })
        );
        assert_eq!(w.ratio, Some(3.0));
        // Not above a factor of 3; and not while the success is low.
        assert_eq!(replay(3.0, &train, &evals).warning, None);
        let low: Vec<(u64, f64)> = evals.iter().map(|&(e, _)| (e, 0.5)).collect();
        assert_eq!(replay(2.0, &train, &low).warning, None);
        // Blocks before episode 200 are skipped: a high first block is no lowest.
        let early: Vec<(u64, f64)> = (1..=300)
            .map(|e| (e, if e <= 50 { 0.1 } else { 1.0 }))
            .collect();
        assert_eq!(replay(2.0, &early, &evals).ratio, Some(1.0));
    }
}
