//! What the paper plots of the weights, as metrics rows: the spread of the predicted weights
//! per iteration (its Figure 3), the median weight by depth `h`, and the median weights of
//! probe sets imagined at several explore temperatures `λ_e` (its Figure 4).

use serde::Serialize;

use crate::algo::imagine::TransitionSets;
use crate::algo::reweight::MetaStats;
use crate::stats::{median, quartiles};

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

/// The spread of one iteration's weights; `scratch` is reused.
pub fn weights_row(
    env_step: u64,
    meta: Option<MetaStats>,
    sets: &TransitionSets,
    weights: &[f32],
    scratch: &mut Vec<f64>,
) -> WeightsRow {
    let [weight_q25, weight_q50, weight_q75] =
        quartiles(weights.iter().map(|&w| f64::from(w)), scratch);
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
