//! Running mean/std normalisation of learner inputs, as stable-baselines3's `VecNormalize`
//! (its `RunningMeanStd`): the statistics start at mean 0, variance 1 and count 1e-4, each new
//! training observation is added (the parallel mean/variance update with a batch of one, in
//! f64) before it is normalised, inputs are scaled to `(x - mean) / sqrt(var + 1e-8)` and
//! clipped to `[-clip, clip]` (SB3's `clip_obs`, 10 by default). The replay buffer keeps raw
//! values, so batches are normalised with the statistics current at sampling time (as SB3's
//! buffers do with `VecNormalize`).

use crate::store::checkpoint::{Checkpoint, CheckpointError};
use crate::store::codec::{Dec, Enc};
use serde::{Deserialize, Serialize};

/// Running mean/std normalisation of observations and goals as stable-baselines3's
/// `VecNormalize` (off by default, as in the reference implementations; clip 10 = SB3's
/// `clip_obs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalizeConfig {
    #[serde(default)]
    pub enabled: bool,
    /// Normalised values are clipped to [-clip, clip].
    #[serde(default = "default_clip")]
    pub clip: f64,
}

fn default_clip() -> f64 {
    10.0
}

impl Default for NormalizeConfig {
    fn default() -> Self {
        NormalizeConfig {
            enabled: false,
            clip: default_clip(),
        }
    }
}

/// SB3's `RunningMeanStd` epsilon: the count the statistics start with.
pub const INITIAL_COUNT: f64 = 1e-4;

#[derive(Debug, Clone, PartialEq)]
pub struct Normalizer {
    count: f64,
    mean: Vec<f64>,
    /// var * count.
    m2: Vec<f64>,
    clip: f64,
}

impl Normalizer {
    pub fn new(dim: usize, clip: f64) -> Self {
        Normalizer {
            count: INITIAL_COUNT,
            mean: vec![0.0; dim],
            m2: vec![INITIAL_COUNT; dim],
            clip,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Adds one observation: with n the count so far and d = x - mean,
    /// mean += d / (n + 1), var * count += d^2 n / (n + 1), count += 1.
    pub fn update(&mut self, x: &[f32]) {
        debug_assert_eq!(x.len(), self.dim());
        let n = self.count;
        let total = n + 1.0;
        for ((m, m2), &v) in self.mean.iter_mut().zip(self.m2.iter_mut()).zip(x) {
            let d = f64::from(v) - *m;
            *m += d / total;
            *m2 += d * d * n / total;
        }
        self.count = total;
    }

    /// The count of the statistics (1e-4 plus the observations added).
    pub fn count(&self) -> f64 {
        self.count
    }

    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Variance of each input (1 before any observation).
    pub fn var(&self) -> Vec<f64> {
        self.m2.iter().map(|m2| m2 / self.count).collect()
    }

    /// Normalises rows of `dim` values in place.
    pub fn apply(&self, rows: &mut [f32]) {
        let scale: Vec<f64> = self.var().iter().map(|v| 1.0 / (v + 1e-8).sqrt()).collect();
        for row in rows.chunks_exact_mut(self.dim()) {
            for ((x, m), s) in row.iter_mut().zip(&self.mean).zip(&scale) {
                *x = ((f64::from(*x) - m) * s).clamp(-self.clip, self.clip) as f32;
            }
        }
    }

    pub fn save(&self, ck: &mut Checkpoint, name: &str) {
        let mut e = Enc::new();
        e.f64(self.count)
            .f64s(&self.mean)
            .f64s(&self.m2)
            .f64(self.clip);
        ck.put(name, e.finish());
    }

    pub fn load(&mut self, ck: &Checkpoint, name: &str) -> Result<(), CheckpointError> {
        let err = |reason: String| CheckpointError::Section {
            section: name.to_string(),
            reason,
        };
        let mut d = Dec::new(ck.get(name)?, "normalizer");
        let count = d.f64().map_err(err)?;
        let mean = d.f64s().map_err(err)?;
        let m2 = d.f64s().map_err(err)?;
        let clip = d.f64().map_err(err)?;
        d.finish().map_err(err)?;
        if mean.len() != self.dim() || m2.len() != self.dim() {
            return Err(err(format!(
                "normalizer has {} inputs, the learner {}",
                mean.len(),
                self.dim()
            )));
        }
        *self = Normalizer {
            count,
            mean,
            m2,
            clip,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// VecNormalize by hand: count 1e-4, mean 0, var 1 at the start; after x_1..x_n the
    /// parallel update gives mean = (sum x) / (n + 1e-4) and
    /// var = (1e-4 + sum (x - mean_n)^2 + n 1e-4 mean_n^2 / (n + 1e-4)) / (n + 1e-4), with
    /// mean_n the plain mean (the prior is one pseudo-observation of weight 1e-4 at 0 with
    /// variance 1).
    #[test]
    fn matches_vec_normalize_by_hand_and_round_trips() {
        let xs = [[1.0f32, 10.0], [2.0, 20.0], [4.0, 40.0], [9.0, 30.0]];
        let mut n = Normalizer::new(2, 5.0);
        assert_eq!(
            (n.count(), n.mean(), n.var()),
            (1e-4, &[0.0, 0.0][..], vec![1.0, 1.0])
        );
        let mut row = [3.0f32, -0.5];
        n.apply(&mut row);
        assert_eq!(
            row,
            [
                3.0 / (1.0f64 + 1e-8).sqrt() as f32,
                -0.5 / (1.0f64 + 1e-8).sqrt() as f32
            ]
        );
        for x in &xs {
            n.update(x);
        }
        let eps = 1e-4;
        let total = 4.0 + eps;
        assert_eq!(n.count(), total);
        for j in 0..2 {
            let col: Vec<f64> = xs.iter().map(|r| f64::from(r[j])).collect();
            let plain = col.iter().sum::<f64>() / 4.0;
            let mean = col.iter().sum::<f64>() / total;
            let var = (eps
                + col.iter().map(|x| (x - plain).powi(2)).sum::<f64>()
                + 4.0 * eps * plain * plain / total)
                / total;
            assert!(
                (n.mean()[j] - mean).abs() < 1e-12,
                "{} vs {mean}",
                n.mean()[j]
            );
            assert!((n.var()[j] - var).abs() < 1e-9, "{} vs {var}", n.var()[j]);
        }
        let mut row = [4.0f32, 1000.0];
        n.apply(&mut row);
        let want = (4.0 - n.mean()[0]) / (n.var()[0] + 1e-8).sqrt();
        assert!((f64::from(row[0]) - want).abs() < 1e-6);
        assert_eq!(row[1], 5.0, "clipped");
        let mut ck = Checkpoint::new();
        n.save(&mut ck, "norm");
        let mut m = Normalizer::new(2, 1.0);
        m.load(&ck, "norm").unwrap();
        assert_eq!(m, n);
        assert!(Normalizer::new(3, 1.0).load(&ck, "norm").is_err());
    }
}
