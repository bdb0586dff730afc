//! [`MujocoTask`]: the one [`Task`] implementation, parameterised by a task [`Definition`].
//!
//! A definition says which model to load, how to read the observation out of the simulation,
//! how to reward and terminate, and how to perturb the initial state; the stepping, validation,
//! buffers and horizon bookkeeping live here once.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use super::simulation::Simulation;
use super::{EnvError, Step, Task, TaskSpec, TaskState};

/// Perturbation of one part of the initial state at reset.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Noise {
    /// `+ U(-c, c)` per component (Gymnasium: `np_random.uniform(-c, c)`).
    Uniform(f64),
    /// `+ c · N(0, 1)` per component (Gymnasium: `c * np_random.standard_normal()`).
    Normal(f64),
}

impl Noise {
    fn sample(self, rng: &mut dyn Rng) -> f64 {
        match self {
            Noise::Uniform(c) => -c + 2.0 * c * rng.random::<f64>(),
            Noise::Normal(c) => {
                let z: f64 = StandardNormal.sample(rng);
                c * z
            }
        }
    }
}

/// The fixed facts of a task definition.
pub(crate) struct Config {
    pub(crate) name: &'static str,
    pub(crate) xml: &'static str,
    pub(crate) frame_skip: usize,
    pub(crate) horizon: usize,
    pub(crate) qpos_noise: Noise,
    pub(crate) qvel_noise: Noise,
    /// Run `mj_rnePostConstraint` after stepping: only where the observation reads `cfrc_ext`.
    pub(crate) rne_post_constraint: bool,
    /// See [`TaskSpec::model_functions_exact`].
    pub(crate) model_functions_exact: bool,
}

/// What distinguishes one task from another.
pub(crate) trait Definition: Send + 'static {
    /// Model, frame skip, horizon, reset noise.
    const CONFIG: Config;

    /// Length of the observation for the loaded model.
    fn obs_dim(&self, sim: &Simulation) -> usize;

    /// Writes the observation of the current simulation state.
    fn observe(&self, sim: &Simulation, obs: &mut [f64]);

    /// What the reported reward needs from before the physics step (Gymnasium's
    /// `x_position_before`); unused by tasks whose reward is on observations.
    fn before_step(&self, _sim: &Simulation) -> f64 {
        0.0
    }

    /// Reward and termination that `step` reports. Unless a definition says otherwise, these are
    /// its own model functions on the observations.
    fn outcome(
        &self,
        _before: f64,
        _sim: &Simulation,
        s: &[f64],
        a: &[f64],
        s_next: &[f64],
    ) -> (f64, bool) {
        (self.reward(s, a, s_next), self.is_terminal(s_next))
    }

    /// `r(s, a, s')` on observations.
    fn reward(&self, s: &[f64], a: &[f64], s_next: &[f64]) -> f64;

    /// `done(s')` on an observation.
    fn is_terminal(&self, s_next: &[f64]) -> bool;
}

/// A task: a simulation stepped and observed as its [`Definition`] says.
pub(crate) struct MujocoTask<D: Definition> {
    definition: D,
    spec: TaskSpec,
    sim: Simulation,
    obs: Vec<f64>,
    prev_obs: Vec<f64>,
    qpos_scratch: Vec<f64>,
    qvel_scratch: Vec<f64>,
    elapsed: usize,
    /// Set by `restore_state`: the next step's pre-step quantity, as the saved run had it.
    restored_before: Option<f64>,
}

impl<D: Definition> MujocoTask<D> {
    /// Loads the model and puts the simulation in its initial state (no noise).
    pub(crate) fn new(definition: D) -> Result<Self, EnvError> {
        let config = &D::CONFIG;
        let sim = Simulation::load(config.xml, config.frame_skip, config.rne_post_constraint)?;
        let obs_dim = definition.obs_dim(&sim);
        let spec = TaskSpec {
            name: config.name,
            xml: config.xml,
            obs_dim,
            act_dim: sim.nu(),
            action_low: sim.ctrl_low.clone(),
            action_high: sim.ctrl_high.clone(),
            horizon: config.horizon,
            frame_skip: config.frame_skip,
            dt: sim.dt(),
            model_functions_exact: config.model_functions_exact,
        };
        let mut task = Self {
            definition,
            spec,
            qpos_scratch: sim.init_qpos.clone(),
            qvel_scratch: sim.init_qvel.clone(),
            sim,
            obs: vec![0.0; obs_dim],
            prev_obs: vec![0.0; obs_dim],
            elapsed: 0,
            restored_before: None,
        };
        task.start_episode();
        Ok(task)
    }

    /// `reset_to` from the scratch state, which is valid by construction.
    fn start_episode(&mut self) {
        let name = self.spec.name;
        if self.sim.reset_to(name, &self.qpos_scratch, &self.qvel_scratch).is_err() {
            unreachable!("scratch state has the model's sizes and finite values");
        }
        self.definition.observe(&self.sim, &mut self.obs);
        self.elapsed = 0;
    }
}

impl<D: Definition> Task for MujocoTask<D> {
    fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut dyn Rng) -> &[f64] {
        let config = &D::CONFIG;
        for (q, q0) in self.qpos_scratch.iter_mut().zip(&self.sim.init_qpos) {
            *q = q0 + config.qpos_noise.sample(rng);
        }
        for (v, v0) in self.qvel_scratch.iter_mut().zip(&self.sim.init_qvel) {
            *v = v0 + config.qvel_noise.sample(rng);
        }
        self.start_episode();
        &self.obs
    }

    fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<&[f64], EnvError> {
        self.sim.reset_to(self.spec.name, qpos, qvel)?;
        self.definition.observe(&self.sim, &mut self.obs);
        self.elapsed = 0;
        Ok(&self.obs)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let before = match self.restored_before.take() {
            Some(before) => before,
            None => self.definition.before_step(&self.sim),
        };
        self.sim.step(self.spec.name, action)?;
        std::mem::swap(&mut self.obs, &mut self.prev_obs);
        self.definition.observe(&self.sim, &mut self.obs);
        let applied = self.sim.data.ctrl();
        let (reward, terminated) =
            self.definition.outcome(before, &self.sim, &self.prev_obs, applied, &self.obs);
        self.elapsed += 1;
        Ok(Step { reward, terminated, truncated: self.elapsed >= self.spec.horizon })
    }

    fn observation(&self) -> &[f64] {
        &self.obs
    }

    fn reward(&self, s: &[f64], a: &[f64], s_next: &[f64]) -> f64 {
        self.definition.reward(s, a, s_next)
    }

    fn is_terminal(&self, s_next: &[f64]) -> bool {
        self.definition.is_terminal(s_next)
    }

    fn qpos(&self) -> &[f64] {
        self.sim.data.qpos()
    }

    fn qvel(&self) -> &[f64] {
        self.sim.data.qvel()
    }

    fn elapsed_steps(&self) -> usize {
        self.elapsed
    }

    fn save_state(&self) -> TaskState {
        TaskState {
            task: self.spec.name.to_string(),
            physics: self.sim.integration_state(),
            observation: self.obs.clone(),
            elapsed_steps: self.elapsed,
            before_step: self
                .restored_before
                .unwrap_or_else(|| self.definition.before_step(&self.sim)),
        }
    }

    fn restore_state(&mut self, state: &TaskState) -> Result<(), EnvError> {
        if state.task != self.spec.name || state.observation.len() != self.obs.len() {
            return Err(EnvError::StateMismatch {
                task: self.spec.name,
                saved: state.task.clone(),
            });
        }
        self.sim.set_integration_state(self.spec.name, &state.physics)?;
        self.obs.copy_from_slice(&state.observation);
        self.elapsed = state.elapsed_steps;
        self.restored_before = Some(state.before_step);
        Ok(())
    }
}

/// `Σ a²` in index order: the action cost of the paper's rewards.
pub(crate) fn squared_norm(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum()
}

/// Writes `parts` one after another into `obs`.
pub(crate) fn concat_into(obs: &mut [f64], parts: &[&[f64]]) {
    let mut at = 0;
    for part in parts {
        obs[at..at + part.len()].copy_from_slice(part);
        at += part.len();
    }
    debug_assert_eq!(at, obs.len(), "observation parts must fill the observation");
}
