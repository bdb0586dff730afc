//! The weight network's input standardisation (docs/design.md §3: features "standardised per
//! dimension (running statistics)"): per-dimension mean and variance over every feature row
//! seen so far, merged batch by batch.

use serde::{Deserialize, Serialize};

use crate::nn::Scalar;

/// A dimension whose standard deviation is below this passes through shifted, not scaled
/// (MBPO's rule for constant inputs): early in training the uncertainty features can be
/// all but constant, and dividing by their spread would blow up the next batch.
const MIN_STD: f64 = 1e-6;

/// Standardised values are clipped to `±CLIP` (Stable-Baselines3's `VecNormalize` clips at 10):
/// a feature far outside everything seen so far says "unusual" as clearly at 10 as at 1000,
/// and the GRU's gates saturate either way.
pub const CLIP: f64 = 10.0;

/// Running per-dimension mean and variance (Chan et al.'s pairwise merge, in f64).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningStandardizer {
    count: u64,
    mean: Vec<f64>,
    /// Sum of squared deviations from `mean`.
    m2: Vec<f64>,
    /// [`RunningStandardizer::scale`] of every dimension, kept with the sums.
    scale: Vec<f64>,
}

impl RunningStandardizer {
    /// No rows seen on `dim` dimensions: the identity until the first [`update`](Self::update).
    pub fn new(dim: usize) -> Self {
        Self { count: 0, mean: vec![0.0; dim], m2: vec![0.0; dim], scale: vec![1.0; dim] }
    }

    /// Width of a row.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Rows seen.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Merges the rows `x` (`dim × n`, row `r` at `r·dim`) into the statistics.
    pub fn update(&mut self, x: &[f32]) {
        let dim = self.dim();
        let n = x.len() / dim.max(1);
        if n == 0 {
            return;
        }
        let (na, nb) = (self.count as f64, n as f64);
        let total = na + nb;
        for j in 0..dim {
            let (mean_b, m2_b) = column_moments(x, dim, j);
            let delta = mean_b - self.mean[j];
            self.mean[j] += delta * nb / total;
            self.m2[j] += m2_b + delta * delta * na * nb / total;
            let std = (self.m2[j] / total).sqrt();
            self.scale[j] = if std < MIN_STD { 1.0 } else { std };
        }
        self.count += n as u64;
    }

    /// Per-dimension mean.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Per-dimension scale: the population standard deviation, or 1 where it is below
    /// `MIN_STD` (and before any row is seen).
    pub fn scale(&self, j: usize) -> f64 {
        self.scale[j]
    }

    /// The statistics as they are kept, for a transport to copy bit for bit: the count, and
    /// per dimension the mean, the sum of squared deviations and the scale.
    pub fn sums(&self) -> (u64, &[f64], &[f64], &[f64]) {
        (self.count, &self.mean, &self.m2, &self.scale)
    }

    /// The same statistics, to be overwritten by a copy of another's [`sums`](Self::sums)
    /// (of the same width).
    pub fn sums_mut(&mut self) -> (&mut u64, &mut Vec<f64>, &mut Vec<f64>, &mut Vec<f64>) {
        (&mut self.count, &mut self.mean, &mut self.m2, &mut self.scale)
    }

    /// Writes `clip((x − μ) / σ, ±CLIP)` of the rows `x` into `out` (same layout).
    pub fn apply<T: Scalar>(&self, x: &[f32], out: &mut [T]) {
        let dim = self.dim();
        for (row, o) in x.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
            for j in 0..dim {
                let z = (f64::from(row[j]) - self.mean[j]) / self.scale[j];
                o[j] = T::of(z.clamp(-CLIP, CLIP));
            }
        }
    }
}

/// The mean of column `j` of the rows `x` (`dim` wide) and the sum of its squared deviations
/// from that mean, in f64 (both 0 for no rows).
pub fn column_moments(x: &[f32], dim: usize, j: usize) -> (f64, f64) {
    let n = (x.len() / dim.max(1)).max(1) as f64;
    let column = x.chunks_exact(dim).map(|row| f64::from(row[j]));
    let mean = column.clone().sum::<f64>() / n;
    (mean, column.map(|v| (v - mean).powi(2)).sum::<f64>())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Merging batch by batch gives the statistics of all rows at once.
    #[test]
    fn merged_batches_match_the_whole() {
        let rows: Vec<f32> = (0..60).map(|i| ((i * 37 % 11) as f32) * 0.3 - 1.0).collect();
        let (mut whole, mut parts) = (RunningStandardizer::new(3), RunningStandardizer::new(3));
        whole.update(&rows);
        for chunk in [&rows[..9], &rows[9..30], &rows[30..]] {
            parts.update(chunk);
        }
        assert_eq!(whole.count(), 20);
        assert_eq!(parts.count(), 20);
        for j in 0..3 {
            let column: Vec<f64> = rows.chunks(3).map(|r| f64::from(r[j])).collect();
            let mean = column.iter().sum::<f64>() / 20.0;
            let std = (column.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 20.0).sqrt();
            for s in [&whole, &parts] {
                assert!((s.mean()[j] - mean).abs() < 1e-12, "mean {j}");
                assert!((s.scale(j) - std).abs() < 1e-12, "std {j}");
            }
        }
    }

    /// Standardised values have mean 0 and spread 1; a constant dimension passes shifted, and
    /// outliers are clipped.
    #[test]
    fn standardises_shifts_constants_and_clips() {
        let rows = [1.0f32, 5.0, 3.0, 5.0, 2.0, 5.0];
        let mut s = RunningStandardizer::new(2);
        let mut out = [0.0f64; 6];
        s.apply(&rows, &mut out);
        assert_eq!(out.map(|v| v as f32), rows, "identity before any update");
        s.update(&rows);
        s.apply(&rows, &mut out);
        let std = (2.0f64 / 3.0).sqrt();
        assert!((out[0] + 1.0 / std).abs() < 1e-12 && (out[2] - 1.0 / std).abs() < 1e-12);
        assert_eq!([out[1], out[3], out[5]], [0.0; 3]);
        let mut far = [0.0f64; 2];
        s.apply(&[1e6, -1e6], &mut far);
        assert_eq!(far, [CLIP, -CLIP]);
    }
}
