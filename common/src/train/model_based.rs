//! The model-based phases of an iteration of Algorithm 1 in one process: the model-trainer's
//! [`Imagination`], weight-meta's [`meta_step`] and the learner's [`ImaginaryLearner`], wired
//! as the pipeline wires them, with one weight network shared where the pipeline keeps a
//! replica in weight-meta and one in the learner. PE-SAC is the same without the weight
//! network: every weight 1.

use serde::{Deserialize, Serialize};

use super::diagnostics::{ProbeRow, WeightsRow};
use super::imaginary_learner::ImaginaryLearner;
use super::imagination::{Imagination, ModelRow};
use super::schedule::learns_weights;
use super::weight_meta::meta_step;
use crate::algo::imagine::TransitionSets;
use crate::algo::model::{FitReport, ModelState};
use crate::algo::pool::ImaginaryPool;
use crate::algo::reweight::{MetaStats, ReweightState, Reweighter};
use crate::algo::sac::{Sac, SacStats};
use crate::config::Config;
use crate::env::Task;
use crate::replay::{Batch, ReplayBuffer};
use crate::rng::{INITIAL, Role, stream};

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

/// The ensemble, the imaginary pool, the weight network and their buffers.
pub(super) struct ModelBased {
    pub(super) imagination: Imagination,
    pub(super) learner: ImaginaryLearner,
    /// The weight network (ReW-PE-SAC with `reweight.learn`).
    pub(super) reweighter: Option<Reweighter>,
    meta_real: Batch,
    /// The iteration's training rollouts, before they join the pool (then the buffers of
    /// an iteration the pool dropped).
    pub(super) sets: TransitionSets,
}

impl ModelBased {
    pub(super) fn new(config: &Config, obs_dim: usize, act_dim: usize) -> Self {
        let reweighter = learns_weights(config).then(|| {
            let mut rng = stream(config.run.seed, Role::WeightMeta, INITIAL);
            Reweighter::new(obs_dim, act_dim, &config.reweight, &mut rng)
        });
        Self {
            imagination: Imagination::new(config, obs_dim, act_dim),
            learner: ImaginaryLearner::new(config),
            reweighter,
            meta_real: Batch::default(),
            sets: TransitionSets::default(),
        }
    }

    pub(super) fn state(&self) -> ModelBasedState {
        let (model, fits) = self.imagination.state();
        ModelBasedState {
            model,
            pool: self.learner.pool.clone(),
            fits,
            reweight: self.reweighter.as_ref().map(|r| r.state.clone()),
        }
    }

    pub(super) fn restore(
        &mut self,
        config: &Config,
        (obs_dim, act_dim): (usize, usize),
        state: ModelBasedState,
    ) -> anyhow::Result<()> {
        self.imagination.restore(state.model, state.fits).map_err(anyhow::Error::msg)?;
        self.learner = ImaginaryLearner::with_pool(state.pool);
        self.reweighter = match state.reweight {
            Some(s) if learns_weights(config) => Some(
                Reweighter::restore(obs_dim, act_dim, &config.reweight, s)
                    .map_err(anyhow::Error::msg)?,
            ),
            None if !learns_weights(config) => None,
            _ => anyhow::bail!(
                "the checkpoint's weight network does not match --algo {} with reweight.learn = {}",
                config.run.algo.name(),
                config.reweight.learn
            ),
        };
        Ok(())
    }

    pub(super) fn refit(&mut self, config: &Config, replay: &ReplayBuffer) -> FitReport {
        self.imagination.refit(config, replay)
    }

    pub(super) fn row<'a>(&self, env_step: u64, report: &'a FitReport) -> ModelRow<'a> {
        self.imagination.row(env_step, report)
    }

    pub(super) fn imagine_meta(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
    ) -> anyhow::Result<()> {
        self.imagination.imagine_meta(config, env_step, task, replay)?;
        Ok(())
    }

    /// The meta step on the sets of [`ModelBased::imagine_meta`], if reweighting.
    pub(super) fn meta_step(
        &mut self,
        config: &Config,
        env_step: u64,
        replay: &ReplayBuffer,
        sac: &Sac<f32>,
    ) -> anyhow::Result<Option<MetaStats>> {
        let Some(reweighter) = self.reweighter.as_mut() else { return Ok(None) };
        let sets = self.imagination.meta_sets();
        meta_step(reweighter, config, env_step, replay, sac, sets, &mut self.meta_real).map(Some)
    }

    /// The training rollouts of the iteration, into [`ModelBased::sets`].
    pub(super) fn imagine(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
        sac: &mut Sac<f32>,
    ) -> anyhow::Result<()> {
        let out = &mut self.sets;
        self.imagination.imagine_train(config, env_step, task, replay, sac, out)
    }

    /// [`ModelBased::sets`] into the pool.
    pub(super) fn add_train_sets(&mut self) -> anyhow::Result<()> {
        let sets = std::mem::take(&mut self.sets);
        if let Some(dropped) = self.learner.add(sets, self.reweighter.as_mut())? {
            self.sets = dropped;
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
        self.learner.weights_row(env_step, meta)
    }

    /// The probe row, when one is due (ReW-PE-SAC only).
    pub(super) fn probe(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
        sac: &mut Sac<f32>,
    ) -> anyhow::Result<Option<ProbeRow>> {
        let Some(reweighter) = self.reweighter.as_mut() else { return Ok(None) };
        let probes = self.imagination.imagine_probes(config, env_step, task, replay, sac)?;
        let Some(probes) = probes else { return Ok(None) };
        self.learner.probe_row(config, env_step, probes, reweighter).map(Some)
    }

    /// The probe row of probes imagined elsewhere (ReW-PE-SAC only).
    pub(super) fn score_probes(
        &mut self,
        config: &Config,
        env_step: u64,
        probes: &[TransitionSets],
    ) -> anyhow::Result<Option<ProbeRow>> {
        let Some(reweighter) = self.reweighter.as_mut() else { return Ok(None) };
        self.learner.probe_row(config, env_step, probes, reweighter).map(Some)
    }

    /// One SAC update on an imaginary minibatch.
    pub(super) fn update(
        &mut self,
        config: &Config,
        sac: &mut Sac<f32>,
    ) -> anyhow::Result<Option<SacStats>> {
        self.learner.update(config, sac, self.reweighter.as_mut())
    }
}
