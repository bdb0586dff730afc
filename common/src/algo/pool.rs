//! The imaginary pool (DESIGN.md §3): the transition sets of the last `retain` iterations,
//! sampled transition by transition, each carrying the weight of its set.

use std::collections::VecDeque;

use rand::Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::imagine::TransitionSets;
use crate::replay::Batch;

/// One iteration's sets and their weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Generation {
    sets: TransitionSets,
    /// `w` of every set (1 for PE-SAC).
    weights: Vec<f32>,
}

/// The sets of the last `retain` iterations (MBPO's model-buffer retention, counted in
/// iterations); a transition is one of a set's `M·B` samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImaginaryPool {
    retain: usize,
    generations: VecDeque<Generation>,
    /// Cumulative transition counts per iteration: a draw's iteration by binary search.
    ends: Vec<usize>,
}

impl ImaginaryPool {
    /// An empty pool keeping `retain` iterations (at least 1).
    pub fn new(retain: usize) -> Self {
        Self { retain: retain.max(1), generations: VecDeque::new(), ends: Vec::new() }
    }

    /// Adds one iteration's sets with weight 1, dropping the oldest iteration beyond `retain`;
    /// returns the dropped sets, so the caller can fill their buffers next (no allocation).
    pub fn push(&mut self, sets: TransitionSets) -> Option<TransitionSets> {
        let (dropped, mut weights) = match self.drop_oldest() {
            Some(g) => (Some(g.sets), g.weights),
            None => (None, Vec::new()),
        };
        weights.clear();
        weights.resize(sets.len(), 1.0);
        self.insert(sets, weights);
        dropped
    }

    /// Adds one iteration's sets with the given per-set weights; returns the dropped
    /// iteration's sets and weights, as [`ImaginaryPool::push`].
    pub fn push_weighted(
        &mut self,
        sets: TransitionSets,
        weights: Vec<f32>,
    ) -> Option<(TransitionSets, Vec<f32>)> {
        let dropped = self.drop_oldest();
        self.insert(sets, weights);
        dropped.map(|g| (g.sets, g.weights))
    }

    /// Recomputes the weights of every held set with `score(sets, weights)` (the newest
    /// `θ_w`, DESIGN.md §3); stops at the first error.
    ///
    /// # Errors
    /// The first error of `score`.
    pub fn rescore<E>(
        &mut self,
        mut score: impl FnMut(&TransitionSets, &mut Vec<f32>) -> Result<(), E>,
    ) -> Result<(), E> {
        self.generations.iter_mut().try_for_each(|g| score(&g.sets, &mut g.weights))
    }

    /// The newest iteration's sets and their weights.
    pub fn newest(&self) -> Option<(&TransitionSets, &[f32])> {
        self.generations.back().map(|g| (&g.sets, &g.weights[..]))
    }

    fn drop_oldest(&mut self) -> Option<Generation> {
        if self.generations.len() == self.retain { self.generations.pop_front() } else { None }
    }

    fn insert(&mut self, sets: TransitionSets, weights: Vec<f32>) {
        self.generations.push_back(Generation { sets, weights });
        self.ends.clear();
        let mut end = 0;
        for g in &self.generations {
            end += g.sets.len() * g.sets.samples;
            self.ends.push(end);
        }
    }

    /// Transitions held (sets × samples).
    pub fn len(&self) -> usize {
        self.ends.last().copied().unwrap_or(0)
    }

    /// Whether no transition is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `n` transitions uniformly with replacement into `batch` (as real ones: `obs` is `ŝ`,
    /// `next_obs` the sample `ŝ^{bm}`, `terminated` its flag) and their sets' weights into
    /// `weights`. Nothing is drawn from an empty pool.
    pub fn sample(&self, n: usize, rng: &mut dyn Rng, batch: &mut Batch, weights: &mut Vec<f32>) {
        batch.n = 0;
        for v in [
            &mut batch.obs,
            &mut batch.actions,
            &mut batch.rewards,
            &mut batch.next_obs,
            &mut batch.terminated,
        ] {
            v.clear();
        }
        batch.indices.clear();
        weights.clear();
        let total = self.len();
        if total == 0 {
            return;
        }
        let ends = &self.ends;
        for _ in 0..n {
            let at = rng.random_range(0..total);
            let gi = ends.partition_point(|&e| e <= at);
            let g = &self.generations[gi];
            let s = &g.sets;
            let (obs, act) = (s.obs_dim, s.act_dim);
            let local = at - (ends[gi] - s.len() * s.samples);
            let (set, k) = (local / s.samples, local);
            batch.obs.extend_from_slice(&s.states[set * obs..(set + 1) * obs]);
            batch.actions.extend_from_slice(&s.actions[set * act..(set + 1) * act]);
            batch.rewards.push(s.rewards[k]);
            batch.next_obs.extend_from_slice(&s.next_states[k * obs..(k + 1) * obs]);
            batch.terminated.push(s.terminals[k]);
            batch.indices.push(at);
            weights.push(g.weights[set]);
        }
        batch.n = n;
    }
}
