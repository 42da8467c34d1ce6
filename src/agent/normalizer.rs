//! Running mean/std normalisation of learner inputs (observation ++ desired goal).
//!
//! Statistics are accumulated in f64 (Welford) from every training input; inputs are scaled to
//! `(x - mean) / sqrt(var + 1e-8)` and clipped to `[-clip, clip]`. The buffer keeps raw values,
//! so batches are normalised with the statistics current at sampling time.

use crate::codec::{Dec, Enc};
use crate::experiment::checkpoint::{Checkpoint, CheckpointError};

#[derive(Debug, Clone, PartialEq)]
pub struct Normalizer {
    count: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
    clip: f64,
}

impl Normalizer {
    pub fn new(dim: usize, clip: f64) -> Self {
        Normalizer {
            count: 0.0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
            clip,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    pub fn update(&mut self, x: &[f32]) {
        debug_assert_eq!(x.len(), self.dim());
        self.count += 1.0;
        for ((m, m2), &v) in self.mean.iter_mut().zip(self.m2.iter_mut()).zip(x) {
            let v = f64::from(v);
            let d = v - *m;
            *m += d / self.count;
            *m2 += d * (v - *m);
        }
    }

    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Population variance of each input.
    pub fn var(&self) -> Vec<f64> {
        let n = self.count.max(1.0);
        self.m2.iter().map(|m2| m2 / n).collect()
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

    #[test]
    fn matches_two_pass_statistics_and_round_trips() {
        let xs = [[1.0f32, 10.0], [2.0, 20.0], [4.0, 40.0], [9.0, 30.0]];
        let mut n = Normalizer::new(2, 5.0);
        for x in &xs {
            n.update(x);
        }
        for j in 0..2 {
            let col: Vec<f64> = xs.iter().map(|r| f64::from(r[j])).collect();
            let mean = col.iter().sum::<f64>() / 4.0;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 4.0;
            assert!((n.mean()[j] - mean).abs() < 1e-12);
            assert!((n.var()[j] - var).abs() < 1e-9);
        }
        let mut row = [4.0f32, 1000.0];
        n.apply(&mut row);
        assert!((f64::from(row[0]) - (4.0 - 4.0) / (9.5f64 + 1e-8).sqrt()).abs() < 1e-6);
        assert_eq!(row[1], 5.0, "clipped");
        let mut ck = Checkpoint::new();
        n.save(&mut ck, "norm");
        let mut m = Normalizer::new(2, 1.0);
        m.load(&ck, "norm").unwrap();
        assert_eq!(m, n);
        assert!(Normalizer::new(3, 1.0).load(&ck, "norm").is_err());
    }
}
