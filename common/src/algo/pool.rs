//! The imaginary pool (docs/design.md §3): the transition sets of the last `retain` iterations,
//! sampled transition by transition, each carrying the weight of its set.
//!
//! With a weight network ([`SetScorer`]), a drawn set's weight is the one the newest `θ_w`
//! gives it from its rollout's stored feature rows (the GRU reads depths `0..h`). Weights are
//! computed lazily: a minibatch rescores just the rollouts it draws from whose weights date
//! from an older scorer version, all of them in one batch — a fraction of the pool per
//! iteration instead of all of it, with the same values.

use std::collections::VecDeque;

use rand::Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::imagine::TransitionSets;
use crate::replay::Batch;

/// What weighs sets: the weight network with its newest parameters and statistics.
pub trait SetScorer {
    /// Why rows could not be scored.
    type Error;

    /// Changes whenever the weights it gives may change (a meta step, new statistics).
    fn version(&self) -> u64;

    /// The weights of sets given by their feature rows (`feature_dim × sets`), rollout ids
    /// and depths, into `weights`.
    ///
    /// # Errors
    /// If the rollout ids and depths do not describe whole rollouts.
    fn score(
        &mut self,
        features: &[f32],
        rollout: &[u32],
        depth: &[u32],
        weights: &mut Vec<f32>,
    ) -> Result<(), Self::Error>;
}

/// One iteration's sets and their weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Generation {
    sets: TransitionSets,
    /// `w` of every set (1 for PE-SAC).
    weights: Vec<f32>,
    /// Per rollout: the scorer version its weights were computed at (`None`: never).
    scored: Vec<Option<u64>>,
    /// The sets of rollout `k`, by depth: `members[first[k]..first[k + 1]]`.
    members: Vec<u32>,
    first: Vec<u32>,
}

impl Generation {
    fn new(sets: TransitionSets, mut weights: Vec<f32>) -> Self {
        let rollouts = sets.rollout.iter().map(|&k| k as usize + 1).max().unwrap_or(0);
        let mut first = vec![0u32; rollouts + 1];
        for &k in &sets.rollout {
            first[k as usize + 1] += 1;
        }
        for k in 0..rollouts {
            first[k + 1] += first[k];
        }
        // Sets come depth by depth, so filling each rollout's slots in order sorts by depth.
        let mut next: Vec<u32> = first[..rollouts].to_vec();
        let mut members = vec![0u32; sets.len()];
        for (i, &k) in sets.rollout.iter().enumerate() {
            members[next[k as usize] as usize] = i as u32;
            next[k as usize] += 1;
        }
        weights.resize(sets.len(), 1.0);
        Self { sets, weights, scored: vec![None; rollouts], members, first }
    }

    fn rollout_sets(&self, k: usize) -> &[u32] {
        &self.members[self.first[k] as usize..self.first[k + 1] as usize]
    }
}

/// Reusable buffers of a draw (scratch: no part of the pool's value).
#[derive(Debug, Clone, Default)]
struct Rescore {
    /// `(generation, transition within it)` of every draw.
    draws: Vec<(usize, usize)>,
    /// `(generation, rollout)` of every rollout to rescore.
    stale: Vec<(usize, usize)>,
    features: Vec<f32>,
    rollout: Vec<u32>,
    depth: Vec<u32>,
    weights: Vec<f32>,
}

impl PartialEq for Rescore {
    /// Scratch buffers are equal whatever they hold.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// The sets of the last `retain` iterations (MBPO's model-buffer retention, counted in
/// iterations); a transition is one of a set's `M·B` samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImaginaryPool {
    retain: usize,
    generations: VecDeque<Generation>,
    /// Cumulative transition counts per iteration: a draw's iteration by binary search.
    ends: Vec<usize>,
    #[serde(skip)]
    rescore: Rescore,
}

impl ImaginaryPool {
    /// An empty pool keeping `retain` iterations (at least 1).
    pub fn new(retain: usize) -> Self {
        Self {
            retain: retain.max(1),
            generations: VecDeque::new(),
            ends: Vec::new(),
            rescore: Rescore::default(),
        }
    }

    /// Adds one iteration's sets with weight 1, dropping the oldest iteration beyond `retain`;
    /// returns the dropped sets, so the caller can fill their buffers next (no allocation).
    pub fn push(&mut self, sets: TransitionSets) -> Option<TransitionSets> {
        let (dropped, mut weights) = match self.drop_oldest() {
            Some(g) => (Some(g.sets), g.weights),
            None => (None, Vec::new()),
        };
        weights.clear();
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

    fn drop_oldest(&mut self) -> Option<Generation> {
        if self.generations.len() == self.retain { self.generations.pop_front() } else { None }
    }

    fn insert(&mut self, sets: TransitionSets, weights: Vec<f32>) {
        self.generations.push_back(Generation::new(sets, weights));
        self.ends.clear();
        let mut end = 0;
        for g in &self.generations {
            end += g.sets.len() * g.sets.samples;
            self.ends.push(end);
        }
    }

    /// Weighs every set of the newest iteration with `scorer` (its diagnostics read them).
    ///
    /// # Errors
    /// The scorer's.
    pub fn score_newest<S: SetScorer>(&mut self, scorer: &mut S) -> Result<(), S::Error> {
        let Some(gi) = self.generations.len().checked_sub(1) else { return Ok(()) };
        let rollouts = self.generations[gi].scored.len();
        self.rescore.stale.clear();
        self.rescore.stale.extend((0..rollouts).map(|k| (gi, k)));
        self.rescore_stale(scorer)
    }

    /// The newest iteration's sets and their weights.
    pub fn newest(&self) -> Option<(&TransitionSets, &[f32])> {
        self.generations.back().map(|g| (&g.sets, &g.weights[..]))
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
    pub fn sample(
        &mut self,
        n: usize,
        rng: &mut dyn Rng,
        batch: &mut Batch,
        weights: &mut Vec<f32>,
    ) {
        self.draw(n, rng);
        self.fill(batch, weights);
    }

    /// [`ImaginaryPool::sample`] with every drawn set weighed by the newest `scorer`: the
    /// rollouts drawn from whose weights are older than its version are rescored first, in
    /// one batch. The draws are those of `sample` with the same generator.
    ///
    /// # Errors
    /// The scorer's; the batch is then empty.
    pub fn sample_scored<S: SetScorer>(
        &mut self,
        n: usize,
        rng: &mut dyn Rng,
        scorer: &mut S,
        batch: &mut Batch,
        weights: &mut Vec<f32>,
    ) -> Result<(), S::Error> {
        self.draw(n, rng);
        let version = scorer.version();
        let r = &mut self.rescore;
        r.stale.clear();
        for &(gi, local) in &r.draws {
            let g = &mut self.generations[gi];
            let k = g.sets.rollout[local / g.sets.samples] as usize;
            if g.scored[k] != Some(version) {
                g.scored[k] = Some(version);
                r.stale.push((gi, k));
            }
        }
        if let Err(e) = self.rescore_stale(scorer) {
            // Not rescored after all: the next draw must try again.
            for &(gi, k) in &self.rescore.stale {
                self.generations[gi].scored[k] = None;
            }
            self.rescore.draws.clear();
            self.fill(batch, weights);
            return Err(e);
        }
        self.fill(batch, weights);
        Ok(())
    }

    /// Rescores the rollouts in `self.rescore.stale` in one batch and stamps them.
    fn rescore_stale<S: SetScorer>(&mut self, scorer: &mut S) -> Result<(), S::Error> {
        let r = &mut self.rescore;
        if r.stale.is_empty() {
            return Ok(());
        }
        r.features.clear();
        r.rollout.clear();
        r.depth.clear();
        for (local, &(gi, k)) in r.stale.iter().enumerate() {
            let g = &self.generations[gi];
            let dim = TransitionSets::feature_dim(g.sets.obs_dim, g.sets.act_dim);
            for &set in g.rollout_sets(k) {
                let set = set as usize;
                r.features.extend_from_slice(&g.sets.features[set * dim..(set + 1) * dim]);
                r.rollout.push(local as u32);
                r.depth.push(g.sets.depth[set]);
            }
        }
        scorer.score(&r.features, &r.rollout, &r.depth, &mut r.weights)?;
        let version = scorer.version();
        let mut at = 0;
        for &(gi, k) in &r.stale {
            let g = &mut self.generations[gi];
            let members = &g.members[g.first[k] as usize..g.first[k + 1] as usize];
            for &set in members {
                g.weights[set as usize] = r.weights[at];
                at += 1;
            }
            g.scored[k] = Some(version);
        }
        Ok(())
    }

    /// `n` uniform draws into `self.rescore.draws` as `(generation, transition)`.
    fn draw(&mut self, n: usize, rng: &mut dyn Rng) {
        let total = self.len();
        let r = &mut self.rescore;
        r.draws.clear();
        if total == 0 {
            return;
        }
        for _ in 0..n {
            let at = rng.random_range(0..total);
            let gi = self.ends.partition_point(|&e| e <= at);
            let s = &self.generations[gi].sets;
            let local = at - (self.ends[gi] - s.len() * s.samples);
            r.draws.push((gi, local));
        }
    }

    /// The drawn transitions into `batch` and their sets' weights into `weights`.
    fn fill(&self, batch: &mut Batch, weights: &mut Vec<f32>) {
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
        for &(gi, local) in &self.rescore.draws {
            let g = &self.generations[gi];
            let s = &g.sets;
            let (obs, act) = (s.obs_dim, s.act_dim);
            let (set, k) = (local / s.samples, local);
            batch.obs.extend_from_slice(&s.states[set * obs..(set + 1) * obs]);
            batch.actions.extend_from_slice(&s.actions[set * act..(set + 1) * act]);
            batch.rewards.push(s.rewards[k]);
            batch.next_obs.extend_from_slice(&s.next_states[k * obs..(k + 1) * obs]);
            batch.terminated.push(s.terminals[k]);
            batch.indices.push(self.ends[gi] - s.len() * s.samples + local);
            weights.push(g.weights[set]);
        }
        batch.n = self.rescore.draws.len();
    }
}

/// Divides `weights` by their mean, so that they average 1 (`reweight.normalize_weights`); all
/// zero (or empty) weights are left as they are.
pub fn normalize_mean(weights: &mut [f32]) {
    let sum: f64 = weights.iter().map(|&w| f64::from(w)).sum();
    if sum > 0.0 {
        let scale = weights.len() as f64 / sum;
        weights.iter_mut().for_each(|w| *w = (f64::from(*w) * scale) as f32);
    }
}
