//! The model-based half of an iteration of Algorithm 1 (PE-SAC: every weight 1): refit the
//! ensemble every `model.train_every` env steps, imagine `N_t` rollouts with the explore
//! policy, and take `K` SAC updates on minibatches of the imaginary pool.

use serde::{Deserialize, Serialize};

use crate::algo::imagine::{Actions, Imaginer, TransitionSets};
use crate::algo::model::{DynamicsModel, FitReport, ModelData, ModelState};
use crate::algo::pool::ImaginaryPool;
use crate::algo::sac::{Sac, SacBatch, SacStats};
use crate::config::Config;
use crate::env::Task;
use crate::nn::with_gemm_threads;
use crate::replay::{Batch, ReplayBuffer};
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
}

/// The ensemble, the imaginary pool and their buffers.
pub(super) struct ModelBased {
    pub(super) model: DynamicsModel,
    pub(super) pool: ImaginaryPool,
    pub(super) fits: u64,
    imaginer: Imaginer,
    sets: TransitionSets,
    starts: Batch,
    batch: Batch,
    weights: Vec<f32>,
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
        Self {
            model: DynamicsModel::new(obs_dim, act_dim, &config.model, &mut rng),
            pool: ImaginaryPool::new(config.imagine.retain),
            fits: 0,
            imaginer: Imaginer::default(),
            sets: TransitionSets::default(),
            starts: Batch::default(),
            batch: Batch::default(),
            weights: Vec::new(),
        }
    }

    pub(super) fn state(&self) -> ModelBasedState {
        ModelBasedState { model: self.model.state(), pool: self.pool.clone(), fits: self.fits }
    }

    pub(super) fn restore(&mut self, state: ModelBasedState) -> anyhow::Result<()> {
        self.model.restore(state.model).map_err(anyhow::Error::msg)?;
        self.pool = state.pool;
        self.fits = state.fits;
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

    /// `N_t` explore rollouts from real start states into the pool.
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
        replay.sample(c.rollouts, &mut rng, &mut self.starts)?;
        let actions = Actions::Explore { sac, temperature: c.explore_temperature as f32 };
        // The members' and the explore policy's products split over `model.threads`.
        with_gemm_threads(config.model.threads, || {
            self.imaginer.rollout(
                &self.model,
                task,
                &self.starts.obs,
                c.horizon,
                c.samples_per_member,
                actions,
                &mut rng,
                &mut self.sets,
            )
        });
        // The iteration the pool drops lends its buffers to the next rollout.
        if let Some(dropped) = self.pool.push(std::mem::take(&mut self.sets)) {
            self.sets = dropped;
        }
        Ok(())
    }

    /// One SAC update on an imaginary minibatch (each sample weighted by its set).
    pub(super) fn update(&mut self, config: &Config, sac: &mut Sac<f32>) -> Option<SacStats> {
        let mut rng = stream(config.run.seed, Role::Learner, sac.state.updates);
        self.pool.sample(config.sac.batch_size, &mut rng, &mut self.batch, &mut self.weights);
        if self.batch.n == 0 {
            return None;
        }
        let view = SacBatch::from(&self.batch);
        // PE-SAC: every weight is 1, so the plain update is the weighted one.
        let weights = self.weights.iter().any(|&w| w != 1.0).then_some(&self.weights[..]);
        Some(sac.update(&view, weights, &mut rng))
    }
}
