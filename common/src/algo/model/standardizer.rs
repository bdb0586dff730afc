//! Per-dimension standardisation of the model's inputs `[s, a]` (docs/design.md §3): fitted on the
//! training data at every refit, applied before every forward pass.

use serde::{Deserialize, Serialize};

/// `x ↦ (x − μ) / σ` per dimension; a constant dimension (σ below 1e-12) keeps σ = 1, as
/// MBPO does, so it passes through shifted instead of exploding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Per-dimension mean.
    pub mean: Vec<f32>,
    /// Per-dimension standard deviation (population).
    pub std: Vec<f32>,
}

impl Standardizer {
    /// The identity on `dim` dimensions.
    pub fn identity(dim: usize) -> Self {
        Self { mean: vec![0.0; dim], std: vec![1.0; dim] }
    }

    /// Fits mean and standard deviation of the rows `x` (`dim × n`, sample `r` at `r·dim`),
    /// accumulating in f64.
    pub fn fit(&mut self, x: &[f32], dim: usize) {
        let n = x.len() / dim.max(1);
        let (mut sum, mut sq) = (vec![0.0f64; dim], vec![0.0f64; dim]);
        for row in x.chunks_exact(dim) {
            for ((s, q), &v) in sum.iter_mut().zip(&mut sq).zip(row) {
                *s += f64::from(v);
                *q += f64::from(v) * f64::from(v);
            }
        }
        let n = n.max(1) as f64;
        self.mean = sum.iter().map(|s| (s / n) as f32).collect();
        self.std = sum
            .iter()
            .zip(&sq)
            .map(|(s, q)| {
                let var = (q / n - (s / n).powi(2)).max(0.0);
                let std = var.sqrt();
                if std < 1e-12 { 1.0 } else { std as f32 }
            })
            .collect();
    }

    /// Writes the standardised rows of `x` into `out` (same layout).
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        let dim = self.mean.len();
        for (row, o) in x.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
            for (((o, &v), &m), &s) in o.iter_mut().zip(row).zip(&self.mean).zip(&self.std) {
                *o = (v - m) / s;
            }
        }
    }
}
