//! What the paper plots of the weights, as metrics rows: the spread of the predicted weights
//! per iteration (its Figure 3), the median weight by depth `h`, and the median weights of
//! probe sets imagined at several explore temperatures `λ_e` (its Figure 4).

use serde::Serialize;

use crate::algo::imagine::TransitionSets;
use crate::algo::reweight::MetaStats;

/// One row of `metrics/weights.jsonl`: an iteration of ReW-PE-SAC.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WeightsRow {
    /// Env steps taken.
    pub env_step: u64,
    /// The meta step of this iteration, if one ran.
    pub meta: Option<MetaStats>,
    /// The iteration's new training sets.
    pub sets: usize,
    /// 25 % point of their weights.
    pub weight_q25: f64,
    /// Median of their weights.
    pub weight_q50: f64,
    /// 75 % point of their weights.
    pub weight_q75: f64,
    /// Median weight of the sets at each depth `h = 0, 1, …` (`None` where no rollout
    /// reached that depth).
    pub median_weight_by_depth: Vec<Option<f64>>,
}

/// One row of `metrics/probes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbeRow {
    /// Env steps taken.
    pub env_step: u64,
    /// `λ_e` of each probe.
    pub temperatures: Vec<f64>,
    /// Median weight of each probe's sets.
    pub median_weight: Vec<f64>,
    /// Sets of each probe.
    pub sets: Vec<usize>,
}

/// The `q` point (0 ≤ q ≤ 1) of sorted values, interpolating linearly between neighbours
/// (NumPy's default); NaN for no values.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => {
            let at = q * (n - 1) as f64;
            let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
            sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
        }
    }
}

/// Sorts `values` (ascending; weights are never NaN) and gives its median.
pub fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    quantile(values, 0.5)
}

/// The spread of one iteration's weights; `scratch` is reused.
pub fn weights_row(
    env_step: u64,
    meta: Option<MetaStats>,
    sets: &TransitionSets,
    weights: &[f32],
    scratch: &mut Vec<f64>,
) -> WeightsRow {
    scratch.clear();
    scratch.extend(weights.iter().map(|&w| f64::from(w)));
    scratch.sort_by(f64::total_cmp);
    let [weight_q25, weight_q50, weight_q75] = [0.25, 0.5, 0.75].map(|q| quantile(scratch, q));
    let depths = sets.depth.iter().map(|&h| h as usize + 1).max().unwrap_or(0);
    let median_weight_by_depth = (0..depths)
        .map(|h| {
            scratch.clear();
            let at_depth = sets.depth.iter().zip(weights).filter(|(d, _)| **d as usize == h);
            scratch.extend(at_depth.map(|(_, &w)| f64::from(w)));
            (!scratch.is_empty()).then(|| median(scratch))
        })
        .collect();
    WeightsRow {
        env_step,
        meta,
        sets: weights.len(),
        weight_q25,
        weight_q50,
        weight_q75,
        median_weight_by_depth,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_as_numpy() {
        let v = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.25), 1.75);
        assert_eq!(quantile(&v, 1.0), 8.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn medians_by_depth_read_only_that_depth() {
        let sets = TransitionSets { depth: vec![0, 0, 0, 1, 1, 2], ..Default::default() };
        let weights = [0.9, 0.8, 0.7, 0.5, 0.3, 0.1];
        let row = weights_row(7, None, &sets, &weights, &mut Vec::new());
        let medians: Vec<f64> = row.median_weight_by_depth.iter().map(|m| m.unwrap()).collect();
        let expected = [0.8f32, 0.4, 0.1].map(f64::from);
        assert!(medians.iter().zip(expected).all(|(m, e)| (m - e).abs() < 1e-7), "{medians:?}");
        assert_eq!(row.sets, 6);
        assert!((row.weight_q50 - f64::from(0.6f32)).abs() < 1e-7);
    }
}
