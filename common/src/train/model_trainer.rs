//! The model-trainer role of Algorithm 1 (PE-SAC, ReW-PE-SAC): refit the ensemble on all real
//! data when due, then imagine the iteration's sets — the meta step's along real action
//! sequences, the training rollouts with the explore policy, the probes. The single process and
//! the model-trainer process both run it.

use std::sync::atomic::AtomicBool;

use super::imagination::{Imagination, ModelRow};
use super::schedule::Due;
use crate::algo::imagine::TransitionSets;
use crate::algo::model::{FitReport, ModelState};
use crate::algo::sac::Sac;
use crate::config::Config;
use crate::env::{Task, make_task};
use crate::replay::ReplayBuffer;

/// What the model-trainer made in one iteration besides the training rollouts.
pub struct Imagined<'a> {
    /// The fit's report, when the ensemble was refitted.
    pub fit: Option<FitReport>,
    /// Fits so far, this one included.
    pub fits: u64,
    /// The meta step's sets, when one is due (ReW-PE-SAC).
    pub meta: Option<&'a TransitionSets>,
    /// The probes, one collection per `reweight.probe_temperatures`, when due.
    pub probes: Option<&'a [TransitionSets]>,
}

impl Imagined<'_> {
    /// The `model.jsonl` row of the iteration's fit, if one ran.
    pub fn model_row(&self, env_step: u64) -> Option<ModelRow<'_>> {
        Some(ModelRow::new(env_step, self.fits, self.fit.as_ref()?))
    }
}

/// The ensemble, its imagination buffers and the task whose reward and termination
/// functions the rollouts use.
pub struct ModelTrainer {
    config: Config,
    imagination: Imagination,
    task: Box<dyn Task>,
}

impl ModelTrainer {
    /// A fresh ensemble for `config`'s task.
    ///
    /// # Errors
    /// If the task cannot be built.
    pub fn new(config: &Config) -> anyhow::Result<Self> {
        let task = make_task(&config.run.task)?;
        let (obs, act) = (task.spec().obs_dim, task.spec().act_dim);
        let imagination = Imagination::new(config, obs, act);
        Ok(Self { config: config.clone(), imagination, task })
    }

    /// Continues from a checkpoint's ensemble after `fits` fits.
    ///
    /// # Errors
    /// If the task cannot be built or the ensemble does not fit `[model]`.
    pub fn restore(config: &Config, model: ModelState, fits: u64) -> anyhow::Result<Self> {
        let mut trainer = Self::new(config)?;
        trainer.imagination.restore(model, fits).map_err(anyhow::Error::msg)?;
        Ok(trainer)
    }

    /// The ensemble's state and the number of fits, for a checkpoint.
    pub fn state(&self) -> (ModelState, u64) {
        self.imagination.state()
    }

    /// The task's widths: states, actions.
    pub fn dims(&self) -> (usize, usize) {
        (self.task.spec().obs_dim, self.task.spec().act_dim)
    }

    /// Fits so far.
    pub fn fits(&self) -> u64 {
        self.imagination.fits()
    }

    /// The ensemble's parameters.
    pub fn model_params(&self) -> &[f32] {
        self.imagination.model_params()
    }

    /// One learning iteration of the model-trainer (Algorithm 1, the "model learning" and
    /// the two imagination blocks): refit the ensemble when `due.fit` (MBPO's and PETS'
    /// bootstrapped ensemble), imagine the meta step's `N_e` sets when `due.meta`, the
    /// `N_t` training rollouts per env step into `train` (whose buffers are reused), and the
    /// probes when `due.probes`. `sac` gives the explore policy. `None` if `stop` was raised
    /// during the fit, which is then not counted.
    ///
    /// # Errors
    /// If the replay buffer is empty or holds no run of `imagine.horizon` steps yet.
    pub fn imagine(
        &mut self,
        due: &Due,
        replay: &ReplayBuffer,
        sac: &mut Sac<f32>,
        train: &mut TransitionSets,
        stop: &AtomicBool,
    ) -> anyhow::Result<Option<Imagined<'_>>> {
        let (config, step, task) = (&self.config, due.env_steps, self.task.as_ref());
        let imagination = &mut self.imagination;
        let mut fit = None;
        if due.fit {
            let Some(report) = imagination.refit_unless_stopped(config, replay, stop) else {
                return Ok(None);
            };
            fit = Some(report);
        }
        if due.meta {
            imagination.imagine_meta(config, step, task, replay)?;
        }
        imagination.imagine_train(config, step, task, replay, sac, train)?;
        if due.probes {
            imagination.imagine_probes(config, step, task, replay, sac)?;
        }
        let imagination = &self.imagination;
        Ok(Some(Imagined {
            fit,
            fits: imagination.fits(),
            meta: due.meta.then(|| imagination.meta_sets()),
            probes: due.probes.then(|| imagination.probe_sets()),
        }))
    }
}
