//! The learner's model-based phases: the iteration's training rollouts join the imaginary
//! pool (their features join the weight network's statistics first), and the `K` SAC updates
//! draw minibatches from the pool, each transition weighted by its set with the newest `θ_w`
//! (1 for PE-SAC). Also the diagnostics that read the weights: the weights row and the probe
//! medians.

use super::diagnostics::{ProbeRow, WeightsRow, weights_row};
use crate::algo::imagine::TransitionSets;
use crate::algo::pool::{ImaginaryPool, normalize_mean};
use crate::algo::reweight::{MetaStats, Reweighter};
use crate::algo::sac::{Sac, SacBatch, SacStats};
use crate::config::Config;
use crate::replay::Batch;
use crate::rng::{Role, stream};
use crate::stats::median;

/// The imaginary pool and the buffers of the updates on it.
pub struct ImaginaryLearner {
    /// The sets of the last `imagine.retain` iterations.
    pub pool: ImaginaryPool,
    batch: Batch,
    weights: Vec<f32>,
    scratch: Vec<f64>,
}

impl ImaginaryLearner {
    /// An empty pool keeping `imagine.retain` iterations.
    pub fn new(config: &Config) -> Self {
        Self::with_pool(ImaginaryPool::new(config.imagine.retain))
    }

    /// Around a restored pool.
    pub fn with_pool(pool: ImaginaryPool) -> Self {
        Self { pool, batch: Batch::default(), weights: Vec::new(), scratch: Vec::new() }
    }

    /// Adds the iteration's training rollouts; when reweighting, their features join the
    /// statistics and they are weighed with the newest `θ_w` (older sets are reweighed when
    /// a minibatch draws them). Returns the sets of the iteration the pool dropped, whose
    /// buffers the next rollouts can reuse.
    ///
    /// # Errors
    /// If the sets' rollout ids and depths do not describe whole rollouts.
    pub fn add(
        &mut self,
        sets: TransitionSets,
        reweighter: Option<&mut Reweighter>,
    ) -> anyhow::Result<Option<TransitionSets>> {
        let Some(reweighter) = reweighter else { return Ok(self.pool.push(sets)) };
        reweighter.observe(&sets);
        let dropped = self.pool.push(sets);
        self.pool.score_newest(reweighter)?;
        Ok(dropped)
    }

    /// The weights row of the newest iteration (call after [`ImaginaryLearner::add`] with a
    /// weight network).
    pub fn weights_row(&mut self, env_step: u64, meta: Option<MetaStats>) -> Option<WeightsRow> {
        let (sets, weights) = self.pool.newest()?;
        Some(weights_row(env_step, meta, sets, weights, &mut self.scratch))
    }

    /// The median weight of each probe's sets (one per `reweight.probe_temperatures`).
    ///
    /// # Errors
    /// If a probe's sets do not describe whole rollouts.
    pub fn probe_row(
        &mut self,
        config: &Config,
        env_step: u64,
        probes: &[TransitionSets],
        reweighter: &mut Reweighter,
    ) -> anyhow::Result<ProbeRow> {
        let mut row = ProbeRow {
            env_step,
            temperatures: config.reweight.probe_temperatures.clone(),
            median_weight: Vec::with_capacity(probes.len()),
            sets: Vec::with_capacity(probes.len()),
        };
        for sets in probes {
            reweighter.score(sets, &mut self.weights)?;
            self.scratch.clear();
            self.scratch.extend(self.weights.iter().map(|&w| f64::from(w)));
            row.median_weight.push(median(&mut self.scratch));
            row.sets.push(sets.len());
        }
        Ok(row)
    }

    /// One SAC update on an imaginary minibatch of `sac.batch_size` transitions, each
    /// weighted by its set (with the newest `θ_w` when reweighting); `None` from an empty
    /// pool.
    ///
    /// # Errors
    /// If a drawn set's rollout is malformed (the weight network cannot read it).
    pub fn update(
        &mut self,
        config: &Config,
        sac: &mut Sac<f32>,
        reweighter: Option<&mut Reweighter>,
    ) -> anyhow::Result<Option<SacStats>> {
        let mut rng = stream(config.run.seed, Role::Learner, sac.state.updates);
        let n = config.sac.batch_size;
        let reweighting = reweighter.is_some();
        match reweighter {
            Some(r) => {
                self.pool.sample_scored(n, &mut rng, r, &mut self.batch, &mut self.weights)?
            }
            None => self.pool.sample(n, &mut rng, &mut self.batch, &mut self.weights),
        }
        if self.batch.n == 0 {
            return Ok(None);
        }
        if reweighting && config.reweight.normalize_weights {
            normalize_mean(&mut self.weights);
        }
        let view = SacBatch::from(&self.batch);
        // PE-SAC: every weight is 1, so the plain update is the weighted one.
        let weights = self.weights.iter().any(|&w| w != 1.0).then_some(&self.weights[..]);
        Ok(Some(sac.update(&view, weights, &mut rng)))
    }
}
