//! What one meta step measured: `J_meta` and its terms, the meta-gradient's size, and the two
//! readings that tell a collapse of the weights apart — the weights of the meta sets
//! themselves (real action sequences, the sets `∇J_meta` is taken on) and the spread of their
//! features against the standardiser's scale. Weights that fall while the features keep their
//! spread say the model's sets hurt `J_meta`; a spread ratio near 0 says the network's input
//! went flat, and its weights can no longer tell sets apart.

use serde::Serialize;

use super::features::{RunningStandardizer, column_moments};
use crate::stats::{median, quartiles};

/// What one meta step measured (the `meta` object of a `metrics/weights.jsonl` row).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct MetaStats {
    /// `J_meta` at `θ'(w)`.
    pub objective: f64,
    /// Its critic term `J_Q(real; θ_q')`.
    pub critic: f64,
    /// Its actor term `J_π(real; θ_π')`.
    pub actor: f64,
    /// Imaginary sets weighed.
    pub sets: usize,
    /// `‖∂J_meta/∂θ_w‖`.
    pub grad_norm: f64,
    /// Root mean square per parameter of the inner step `θ_q' − θ_q`.
    pub critic_step_rms: f64,
    /// Root mean square per parameter of the inner step `θ_π' − θ_π`.
    pub actor_step_rms: f64,
    /// 25 % point of the meta sets' weights (before this step's update of `θ_w`).
    pub meta_weight_q25: f64,
    /// Median of the meta sets' weights.
    pub meta_weight_q50: f64,
    /// 75 % point of the meta sets' weights.
    pub meta_weight_q75: f64,
    /// Median over feature dimensions of the standardiser's scale (its running standard
    /// deviation, with the meta sets merged in).
    pub feature_scale: f64,
    /// Median over feature dimensions of the meta sets' own standard deviation.
    pub feature_spread: f64,
    /// Median over feature dimensions of spread / scale: about 1 while the sets vary as much
    /// as everything seen so far, near 0 when the standardised input is all but constant.
    pub feature_spread_ratio: f64,
}

impl MetaStats {
    /// The statistics in a fixed order, for the pipeline's `weights` frame.
    pub fn to_array(&self) -> [f64; Self::LEN] {
        [
            self.objective,
            self.critic,
            self.actor,
            self.sets as f64,
            self.grad_norm,
            self.critic_step_rms,
            self.actor_step_rms,
            self.meta_weight_q25,
            self.meta_weight_q50,
            self.meta_weight_q75,
            self.feature_scale,
            self.feature_spread,
            self.feature_spread_ratio,
        ]
    }

    /// The inverse of [`MetaStats::to_array`].
    pub fn from_array(a: &[f64; Self::LEN]) -> Self {
        Self {
            objective: a[0],
            critic: a[1],
            actor: a[2],
            sets: a[3] as usize,
            grad_norm: a[4],
            critic_step_rms: a[5],
            actor_step_rms: a[6],
            meta_weight_q25: a[7],
            meta_weight_q50: a[8],
            meta_weight_q75: a[9],
            feature_scale: a[10],
            feature_spread: a[11],
            feature_spread_ratio: a[12],
        }
    }

    /// Values in [`MetaStats::to_array`].
    pub const LEN: usize = 13;
}

/// The buffers of [`weight_and_feature_spread`].
#[derive(Debug, Clone, Default)]
pub struct SpreadScratch {
    sorted: Vec<f64>,
    spread: Vec<f64>,
    ratio: Vec<f64>,
}

/// Fills the weight quartiles and feature readings of `stats` from the meta sets' `weights`
/// and feature rows `features` (`dim` wide) and the standardiser they were merged into.
pub fn weight_and_feature_spread(
    stats: &mut MetaStats,
    weights: &[f32],
    features: &[f32],
    standardizer: &RunningStandardizer,
    scratch: &mut SpreadScratch,
) {
    let [q25, q50, q75] = quartiles(weights.iter().map(|&w| f64::from(w)), &mut scratch.sorted);
    (stats.meta_weight_q25, stats.meta_weight_q50, stats.meta_weight_q75) = (q25, q50, q75);
    let dim = standardizer.dim();
    let rows = (features.len() / dim.max(1)).max(1) as f64;
    scratch.spread.clear();
    scratch.ratio.clear();
    for j in 0..dim {
        let std = (column_moments(features, dim, j).1 / rows).sqrt();
        scratch.spread.push(std);
        scratch.ratio.push(std / standardizer.scale(j));
    }
    scratch.sorted.clear();
    scratch.sorted.extend((0..dim).map(|j| standardizer.scale(j)));
    stats.feature_scale = median(&mut scratch.sorted);
    stats.feature_spread = median(&mut scratch.spread);
    stats.feature_spread_ratio = median(&mut scratch.ratio);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_array_round_trips() {
        let a: [f64; MetaStats::LEN] = std::array::from_fn(|i| i as f64 * 1.5 + 0.25);
        let mut a = a;
        a[3] = 160.0;
        assert_eq!(MetaStats::from_array(&a).to_array(), a);
    }

    /// A batch as varied as the statistics reads a ratio of 1; a constant batch reads 0.
    #[test]
    fn the_spread_ratio_tells_flat_features_apart() {
        let rows: Vec<f32> = (0..40).map(|i| ((i * 7 % 13) as f32) * 0.5).collect();
        let mut standardizer = RunningStandardizer::new(2);
        standardizer.update(&rows);
        let (mut stats, mut scratch) = (MetaStats::default(), SpreadScratch::default());
        let weights = [0.1, 0.2, 0.3, 0.4, 0.5];
        weight_and_feature_spread(&mut stats, &weights, &rows, &standardizer, &mut scratch);
        assert!((stats.feature_spread_ratio - 1.0).abs() < 1e-12, "{stats:?}");
        assert!((stats.meta_weight_q50 - f64::from(0.3f32)).abs() < 1e-12);
        assert!((stats.feature_spread - stats.feature_scale).abs() < 1e-12);
        let flat = vec![2.0f32; 40];
        weight_and_feature_spread(&mut stats, &weights, &flat, &standardizer, &mut scratch);
        assert_eq!((stats.feature_spread, stats.feature_spread_ratio), (0.0, 0.0));
    }
}
