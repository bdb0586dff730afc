//! The model-trainer's phases of Algorithm 1: refit the ensemble on all real data, imagine the
//! meta step's sets along real action sequences (ReW-PE-SAC), imagine the training rollouts
//! with the explore policy, and the diagnostic probe rollouts. Each draws from its own stream
//! of the iteration, so the single-process trainer and the model-trainer process imagine the
//! same sets.

use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::algo::imagine::{Actions, Imaginer, Rollouts, TransitionSets};
use crate::algo::model::{DynamicsModel, FitReport, ModelData, ModelState};
use crate::algo::sac::Sac;
use crate::config::Config;
use crate::env::Task;
use crate::nn::with_gemm_threads;
use crate::replay::{Batch, ReplayBuffer, SequenceBatch};
use crate::rng::{INITIAL, Role, stream};

/// One row of `metrics/model.jsonl`.
#[derive(Debug, Serialize)]
pub struct ModelRow<'a> {
    env_step: u64,
    fit: u64,
    /// The fit's report.
    #[serde(flatten)]
    pub report: &'a FitReport,
    holdout_mse_mean: f64,
}

impl<'a> ModelRow<'a> {
    /// The row of fit number `fit` (from 1), which `report` describes.
    pub fn new(env_step: u64, fit: u64, report: &'a FitReport) -> Self {
        let n = report.holdout_mse.len().max(1) as f64;
        let holdout_mse_mean = report.holdout_mse.iter().sum::<f64>() / n;
        Self { env_step, fit, report, holdout_mse_mean }
    }
}

/// The ensemble and the buffers of imagination.
pub struct Imagination {
    model: DynamicsModel,
    fits: u64,
    imaginer: Imaginer,
    meta_sets: TransitionSets,
    probe_sets: Vec<TransitionSets>,
    sequences: SequenceBatch,
    starts: Batch,
}

impl Imagination {
    /// A fresh ensemble for `config`'s task dimensions (drawn from the model-trainer's stream).
    pub fn new(config: &Config, obs_dim: usize, act_dim: usize) -> Self {
        let mut rng = stream(config.run.seed, Role::ModelTrainer, INITIAL);
        Self {
            model: DynamicsModel::new(obs_dim, act_dim, &config.model, &mut rng),
            fits: 0,
            imaginer: Imaginer::default(),
            meta_sets: TransitionSets::default(),
            probe_sets: Vec::new(),
            sequences: SequenceBatch::default(),
            starts: Batch::default(),
        }
    }

    /// The ensemble's state and the number of fits, for a checkpoint.
    pub fn state(&self) -> (ModelState, u64) {
        (self.model.state(), self.fits)
    }

    /// Continues from a checkpoint's ensemble after `fits` fits.
    ///
    /// # Errors
    /// If the ensemble does not fit `[model]`.
    pub fn restore(&mut self, model: ModelState, fits: u64) -> Result<(), String> {
        self.model.restore(model)?;
        self.fits = fits;
        Ok(())
    }

    /// The ensemble's parameters.
    pub fn model_params(&self) -> &[f32] {
        self.model.params()
    }

    /// Fits so far.
    pub fn fits(&self) -> u64 {
        self.fits
    }

    /// The sets of the last [`Imagination::imagine_meta`].
    pub fn meta_sets(&self) -> &TransitionSets {
        &self.meta_sets
    }

    /// The probes of the last [`Imagination::imagine_probes`].
    pub fn probe_sets(&self) -> &[TransitionSets] {
        &self.probe_sets
    }

    /// Refits on all real data (bootstrap draws from the stream of this fit).
    pub fn refit(&mut self, config: &Config, replay: &ReplayBuffer) -> FitReport {
        let never = AtomicBool::new(false);
        let report = self.refit_unless_stopped(config, replay, &never);
        report.unwrap_or_else(|| unreachable!("a fit that nothing stops runs to its end"))
    }

    /// [`Imagination::refit`], given up (`None`, the fit not counted) once `stop` is raised.
    pub fn refit_unless_stopped(
        &mut self,
        config: &Config,
        replay: &ReplayBuffer,
        stop: &AtomicBool,
    ) -> Option<FitReport> {
        let mut rng = stream(config.run.seed, Role::ModelTrainer, self.fits);
        let data = ModelData::from_replay(replay);
        let report = self.model.fit_unless_stopped(&data, &config.model, &mut rng, stop)?;
        self.fits += 1;
        Some(report)
    }

    /// `N_e` rollouts from real start states along their real action sequences (Algorithm
    /// 1's first imagination): the sets of the meta step, when one is due.
    ///
    /// # Errors
    /// If the replay buffer holds no run of `imagine.horizon` steps yet.
    pub fn imagine_meta(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
    ) -> anyhow::Result<()> {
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
        let (with, starts) = (rollouts_of(&self.model, task, config), &self.starts.obs);
        let (imaginer, out) = (&mut self.imaginer, &mut self.meta_sets);
        with_gemm_threads(config.model.threads, || {
            imaginer.rollout(with, starts, actions, &mut rng, out)
        });
        Ok(())
    }

    /// `N_t` explore rollouts per env step of the iteration from real start states, into
    /// `out` (whose buffers are reused).
    ///
    /// # Errors
    /// If the replay buffer is empty.
    pub fn imagine_train(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
        sac: &mut Sac<f32>,
        out: &mut TransitionSets,
    ) -> anyhow::Result<()> {
        let c = &config.imagine;
        let mut rng = stream(config.run.seed, Role::Imagine, env_step);
        let rollouts = c.rollouts * config.pipeline.steps_per_iteration() as usize;
        replay.sample(rollouts, &mut rng, &mut self.starts)?;
        let actions = Actions::Explore { sac, temperature: c.explore_temperature as f32 };
        let (with, starts) = (rollouts_of(&self.model, task, config), &self.starts.obs);
        let imaginer = &mut self.imaginer;
        with_gemm_threads(config.model.threads, || {
            imaginer.rollout(with, starts, actions, &mut rng, out)
        });
        Ok(())
    }

    /// ReW-PE-SAC, every `reweight.probe_every` env steps: `reweight.probe_rollouts` explore
    /// rollouts at each of `reweight.probe_temperatures`, from their own stream (probes never
    /// feed training), when they are due.
    ///
    /// # Errors
    /// If the replay buffer is empty.
    pub fn imagine_probes(
        &mut self,
        config: &Config,
        env_step: u64,
        task: &dyn Task,
        replay: &ReplayBuffer,
        sac: &mut Sac<f32>,
    ) -> anyhow::Result<()> {
        let r = &config.reweight;
        let mut rng = stream(config.run.seed, Role::Probe, env_step);
        self.probe_sets.resize_with(r.probe_temperatures.len(), TransitionSets::default);
        for (&temperature, out) in r.probe_temperatures.iter().zip(&mut self.probe_sets) {
            replay.sample(r.probe_rollouts, &mut rng, &mut self.starts)?;
            let actions = Actions::Explore { sac: &mut *sac, temperature: temperature as f32 };
            let (with, starts) = (rollouts_of(&self.model, task, config), &self.starts.obs);
            let imaginer = &mut self.imaginer;
            with_gemm_threads(config.model.threads, || {
                imaginer.rollout(with, starts, actions, &mut rng, out)
            });
        }
        Ok(())
    }
}

/// The rollouts of `config`'s imagination: `imagine.horizon` steps with
/// `imagine.samples_per_member` draws per member from every start state, run on
/// `model.threads` (the members' and the policy's products split).
fn rollouts_of<'a>(model: &'a DynamicsModel, task: &'a dyn Task, config: &Config) -> Rollouts<'a> {
    let c = &config.imagine;
    Rollouts { model, task, horizon: c.horizon, per_member: c.samples_per_member }
}
