//! The model-based phases of an iteration of Algorithm 1: refit the ensemble every
//! `model.train_every` env steps; for ReW-PE-SAC imagine `N_e` sets along real action
//! sequences and take a meta step of the weight network; imagine `N_t` rollouts with the
//! explore policy into the pool (reweighted with the newest `θ_w`); take `K` SAC updates on
//! minibatches of the pool. PE-SAC is the same without the weight block: every weight 1.

use serde::{Deserialize, Serialize};

use super::diagnostics::{ProbeRow, WeightsRow, median, weights_row};
use crate::algo::imagine::{Actions, Imaginer, TransitionSets};
use crate::algo::model::{DynamicsModel, FitReport, ModelData, ModelState};
use crate::algo::pool::{ImaginaryPool, normalize_mean};
use crate::algo::reweight::{MetaStats, ReweightState, Reweighter};
use crate::algo::sac::{Sac, SacBatch, SacStats};
use crate::config::Config;
use crate::env::Task;
use crate::nn::with_gemm_threads;
use crate::replay::{Batch, ReplayBuffer, SequenceBatch};
use crate::rng::{Role, stream};

/// What a checkpoint holds of the model-based part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelBasedState {
    /// The ensemble.
    pub model: ModelState,
    /// The imaginary pool.
    pub pool: ImaginaryPool,
    /// Fits so far.
    pub fits: u64,
    /// The weight network (ReW-PE-SAC with `reweight.learn`).
    pub reweight: Option<ReweightState>,
}

/// The ensemble, the imaginary pool, the weight learner and their buffers.
pub(super) struct ModelBased {
    pub(super) model: DynamicsModel,
    pub(super) pool: ImaginaryPool,
    pub(super) fits: u64,
    /// The weight network (ReW-PE-SAC with `reweight.learn`).
    pub(super) reweighter: Option<Reweighter>,
    imaginer: Imaginer,
    sets: TransitionSets,
    meta_sets: TransitionSets,
    probe_sets: TransitionSets,
    sequences: SequenceBatch,
    starts: Batch,
    batch: Batch,
    weights: Vec<f32>,
    scratch: Vec<f64>,
}

/// One row of `metrics/model.jsonl`.
#[derive(Debug, Serialize)]
pub(super) struct ModelRow<'a> {
    env_step: u64,
    fit: u64,
    #[serde(flatten)]
    report: &'a FitReport,
    holdout_mse_mean: f64,
}

impl ModelBased {
    pub(super) fn new(config: &Config, obs_dim: usize, act_dim: usize) -> Self {
        let mut rng = stream(config.run.seed, Role::ModelTrainer, u64::MAX);
        let model = DynamicsModel::new(obs_dim, act_dim, &config.model, &mut rng);
        let reweighter = reweighting(config).then(|| {
            let mut rng = stream(config.run.seed, Role::WeightMeta, u64::MAX);
            Reweighter::new(obs_dim, act_dim, &config.reweight, &mut rng)
        });
        Self {
            model,
            pool: ImaginaryPool::new(config.imagine.retain),
            fits: 0,
            reweighter,
            imaginer: Imaginer::default(),
            sets: TransitionSets::default(),
            meta_sets: TransitionSets::default(),
            probe_sets: TransitionSets::default(),
            sequences: SequenceBatch::default(),
            starts: Batch::default(),
            batch: Batch::default(),
            weights: Vec::new(),
            scratch: Vec::new(),
        }
    }

    pub(super) fn state(&self) -> ModelBasedState {
        ModelBasedState {
            model: self.model.state(),
            pool: self.pool.clone(),
            fits: self.fits,
            reweight: self.reweighter.as_ref().map(|r| r.state.clone()),
        }
    }

    pub(super) fn restore(
        &mut self,
        config: &Config,
        state: ModelBasedState,
    ) -> anyhow::Result<()> {
        self.model.restore(state.model).map_err(anyhow::Error::msg)?;
        self.pool = state.pool;
        self.fits = state.fits;
        let spec = (self.model.obs_dim(), self.model.act_dim());
        self.reweighter = match state.reweight {
            Some(s) if reweighting(config) => Some(
                Reweighter::restore(spec.0, spec.1, &config.reweight, s)
                    .map_err(anyhow::Error::msg)?,
            ),
            None if !reweighting(config) => None,
            _ => anyhow::bail!(
                "the checkpoint's weight network does not match --algo {} with reweight.learn = {}",
                config.run.algo.name(),
                config.reweight.learn
            ),
        };
        Ok(())
    }

    /// Refits on all real data; returns the metrics row.
    pub(super) fn refit(&mut self, config: &Config, replay: &ReplayBuffer) -> FitReport {
        let mut rng = stream(config.run.seed, Role::ModelTrainer, self.fits);
        let report = self.model.fit(&ModelData::from_replay(replay), &config.model, &mut rng);
        self.fits += 1;
        report
    }

    pub(super) fn row<'a>(&self, env_step: u64, report: &'a FitReport) -> ModelRow<'a> {
        let n = report.holdout_mse.len().max(1) as f64;
        ModelRow {
            env_step,
            fit: self.fits,
            report,
            holdout_mse_mean: report.holdout_mse.iter().sum::<f64>() / n,
        }
    }

    /// `N_e` rollouts from real start states along their real action sequences (Algorithm
    /// 1's first imagination): the sets of the meta step (nothing without a weight network).
    pub(super) fn imagine_meta(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
    ) -> anyhow::Result<()> {
        if self.reweighter.is_none() {
            return Ok(());
        }
        let (h, r) = (config.imagine.horizon, &config.reweight);
        let mut rng = stream(config.run.seed, Role::MetaImagine, env_step);
        replay.sample_subsequences(h, r.meta_rollouts, &mut rng, &mut self.sequences)?;
        let obs = self.model.obs_dim();
        self.starts.obs.clear();
        for k in 0..self.sequences.n {
            let first = k * h * obs;
            self.starts.obs.extend_from_slice(&self.sequences.obs[first..first + obs]);
        }
        let actions = Actions::Replayed(&self.sequences.actions);
        let (model, starts) = (&self.model, &self.starts.obs);
        roll(
            &mut self.imaginer,
            model,
            task,
            config,
            starts,
            actions,
            &mut rng,
            &mut self.meta_sets,
        );
        Ok(())
    }

    /// The meta step of the weight network on the sets of [`ModelBased::imagine_meta`]
    /// and `N_v` real transitions, if reweighting and one is due.
    pub(super) fn meta_step(
        &mut self,
        config: &Config,
        env_step: u64,
        replay: &ReplayBuffer,
        sac: &Sac<f32>,
    ) -> anyhow::Result<Option<MetaStats>> {
        let Some(reweighter) = self.reweighter.as_mut() else { return Ok(None) };
        let mut rng = stream(config.run.seed, Role::WeightMeta, env_step);
        replay.sample(config.reweight.meta_batch, &mut rng, &mut self.batch)?;
        let stats = with_gemm_threads(config.sac.threads, || {
            reweighter.meta_step(sac, &self.meta_sets, &self.batch, &mut rng)
        })?;
        Ok(Some(stats))
    }

    /// `N_t` explore rollouts per env step of the iteration from real start states into the
    /// pool; when reweighting, their
    /// features join the statistics and they are weighed with the newest `θ_w` (older sets
    /// are reweighed when a minibatch draws them).
    pub(super) fn imagine(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
        sac: &mut Sac<f32>,
    ) -> anyhow::Result<()> {
        let c = &config.imagine;
        let mut rng = stream(config.run.seed, Role::Imagine, env_step);
        let rollouts = c.rollouts * config.pipeline.steps_per_iteration() as usize;
        replay.sample(rollouts, &mut rng, &mut self.starts)?;
        let actions = Actions::Explore { sac, temperature: c.explore_temperature as f32 };
        let (model, starts) = (&self.model, &self.starts.obs);
        roll(&mut self.imaginer, model, task, config, starts, actions, &mut rng, &mut self.sets);
        if let Some(reweighter) = self.reweighter.as_mut() {
            reweighter.observe(&self.sets);
        }
        // The iteration the pool drops lends its buffers to the next rollout.
        if let Some(dropped) = self.pool.push(std::mem::take(&mut self.sets)) {
            self.sets = dropped;
        }
        if let Some(reweighter) = self.reweighter.as_mut() {
            self.pool.score_newest(reweighter)?;
        }
        Ok(())
    }

    /// The weights row of the iteration just imagined (ReW-PE-SAC only).
    pub(super) fn weights_row(
        &mut self,
        env_step: u64,
        meta: Option<MetaStats>,
    ) -> Option<WeightsRow> {
        self.reweighter.as_ref()?;
        let (sets, weights) = self.pool.newest()?;
        Some(weights_row(env_step, meta, sets, weights, &mut self.scratch))
    }

    /// Median weights of `reweight.probe_rollouts` explore rollouts at each of
    /// `reweight.probe_temperatures`, from their own stream: probes never feed training.
    pub(super) fn probe(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
        sac: &mut Sac<f32>,
    ) -> anyhow::Result<Option<ProbeRow>> {
        let r = &config.reweight;
        let Some(reweighter) = self.reweighter.as_mut() else { return Ok(None) };
        if r.probe_temperatures.is_empty() || !env_step.is_multiple_of(r.probe_every) {
            return Ok(None);
        }
        let mut rng = stream(config.run.seed, Role::Probe, env_step);
        let mut row = ProbeRow {
            env_step,
            temperatures: r.probe_temperatures.clone(),
            median_weight: Vec::new(),
            sets: Vec::new(),
        };
        for &temperature in &r.probe_temperatures {
            replay.sample(r.probe_rollouts, &mut rng, &mut self.starts)?;
            let actions = Actions::Explore { sac, temperature: temperature as f32 };
            let (model, starts, out) = (&self.model, &self.starts.obs, &mut self.probe_sets);
            roll(&mut self.imaginer, model, task, config, starts, actions, &mut rng, out);
            reweighter.score(&self.probe_sets, &mut self.weights)?;
            self.scratch.clear();
            self.scratch.extend(self.weights.iter().map(|&w| f64::from(w)));
            row.median_weight.push(median(&mut self.scratch));
            row.sets.push(self.probe_sets.len());
        }
        Ok(Some(row))
    }

    /// One SAC update on an imaginary minibatch, each sample weighted by its set (with the
    /// newest `θ_w` when reweighting).
    pub(super) fn update(
        &mut self,
        config: &Config,
        sac: &mut Sac<f32>,
    ) -> anyhow::Result<Option<SacStats>> {
        let mut rng = stream(config.run.seed, Role::Learner, sac.state.updates);
        let n = config.sac.batch_size;
        match self.reweighter.as_mut() {
            Some(r) => {
                self.pool.sample_scored(n, &mut rng, r, &mut self.batch, &mut self.weights)?
            }
            None => self.pool.sample(n, &mut rng, &mut self.batch, &mut self.weights),
        }
        if self.batch.n == 0 {
            return Ok(None);
        }
        if self.reweighter.is_some() && config.reweight.normalize_weights {
            normalize_mean(&mut self.weights);
        }
        let view = SacBatch::from(&self.batch);
        // PE-SAC: every weight is 1, so the plain update is the weighted one.
        let weights = self.weights.iter().any(|&w| w != 1.0).then_some(&self.weights[..]);
        Ok(Some(sac.update(&view, weights, &mut rng)))
    }
}

/// Rollouts of `imagine.horizon` steps with `imagine.samples_per_member` draws per member
/// from every start state, on `model.threads` (the members' and the policy's products split).
#[allow(clippy::too_many_arguments)]
fn roll(
    imaginer: &mut Imaginer,
    model: &DynamicsModel,
    task: &dyn Task,
    config: &Config,
    starts: &[f32],
    actions: Actions<'_>,
    rng: &mut dyn rand::Rng,
    out: &mut TransitionSets,
) {
    let c = &config.imagine;
    with_gemm_threads(config.model.threads, || {
        imaginer.rollout(model, task, starts, c.horizon, c.samples_per_member, actions, rng, out)
    });
}

/// Whether the run learns weights: ReW-PE-SAC with `reweight.learn`.
fn reweighting(config: &Config) -> bool {
    config.run.algo == crate::config::Algo::RewPeSac && config.reweight.learn
}
