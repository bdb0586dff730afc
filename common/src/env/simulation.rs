//! One MuJoCo model and its data, stepped with a frame skip.

use std::sync::Arc;

use mujoco_rs::prelude::*;

use super::EnvError;

/// `mjSTATE_INTEGRATION`: everything `mj_step` reads.
const INTEGRATION: u32 = MjtState::mjSTATE_INTEGRATION as u32;
use super::assets::asset_path;

/// A loaded MJCF model with its simulation state.
pub(crate) struct Simulation {
    pub(crate) model: Arc<MjModel>,
    pub(crate) data: MjData<Arc<MjModel>>,
    pub(crate) frame_skip: usize,
    pub(crate) ctrl_low: Vec<f64>,
    pub(crate) ctrl_high: Vec<f64>,
    /// `qpos` / `qvel` after `mj_resetData` (Gymnasium's `init_qpos` / `init_qvel`).
    pub(crate) init_qpos: Vec<f64>,
    pub(crate) init_qvel: Vec<f64>,
    /// Whether to run `mj_rnePostConstraint` after stepping (needed for `cfrc_ext`).
    pub(crate) rne_post_constraint: bool,
}

impl Simulation {
    /// Loads `xml` from the assets folder.
    pub(crate) fn load(
        xml: &str,
        frame_skip: usize,
        rne_post_constraint: bool,
    ) -> Result<Self, EnvError> {
        let path = asset_path(xml)?;
        super::mujoco_log::route_to_tracing();
        let model = MjModel::from_xml(&path)
            .map_err(|e| EnvError::ModelLoad { path: path.clone(), message: format!("{e:?}") })?;
        let model = Arc::new(model);
        let mut data = MjData::new(model.clone());
        data.reset();
        let (ctrl_low, ctrl_high) = model.actuator_ctrlrange().iter().map(|r| (r[0], r[1])).unzip();
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        Ok(Self {
            model,
            data,
            frame_skip,
            ctrl_low,
            ctrl_high,
            init_qpos,
            init_qvel,
            rne_post_constraint,
        })
    }

    /// Number of actuators.
    pub(crate) fn nu(&self) -> usize {
        self.ctrl_low.len()
    }

    /// Seconds per environment step, computed as Gymnasium does (`timestep * frame_skip`).
    pub(crate) fn dt(&self) -> f64 {
        self.model.opt().timestep * self.frame_skip as f64
    }

    /// `mj_resetData`, then the given state, then `mj_forward` (Gymnasium's reset + `set_state`).
    pub(crate) fn reset_to(
        &mut self,
        task: &'static str,
        qpos: &[f64],
        qvel: &[f64],
    ) -> Result<(), EnvError> {
        check_state(task, "qpos", qpos, self.init_qpos.len())?;
        check_state(task, "qvel", qvel, self.init_qvel.len())?;
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        Ok(())
    }

    /// `mj_getState(mjSTATE_INTEGRATION)`: what the next `mj_step` depends on.
    pub(crate) fn integration_state(&self) -> Vec<f64> {
        self.data.state(INTEGRATION).into_vec()
    }

    /// `mj_setState(mjSTATE_INTEGRATION)` after checking the length and finiteness.
    pub(crate) fn set_integration_state(
        &mut self,
        task: &'static str,
        state: &[f64],
    ) -> Result<(), EnvError> {
        check_state(task, "integration state", state, self.model.state_size(INTEGRATION))?;
        self.data
            .set_state(state, INTEGRATION)
            .map_err(|e| EnvError::StateMismatch { task, saved: e.to_string() })
    }

    /// Checks `action`, writes it clipped to `ctrlrange` into `ctrl` (f64, no rounding), and
    /// takes `frame_skip` MuJoCo steps. The clipped action stays readable in `ctrl()`.
    pub(crate) fn step(&mut self, task: &'static str, action: &[f64]) -> Result<(), EnvError> {
        let nu = self.nu();
        if action.len() != nu {
            return Err(EnvError::ActionLength { task, expected: nu, got: action.len() });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
            return Err(EnvError::NonFiniteAction { task, index, value });
        }
        let ctrl = self.data.ctrl_mut();
        for i in 0..nu {
            ctrl[i] = action[i].clamp(self.ctrl_low[i], self.ctrl_high[i]);
        }
        for _ in 0..self.frame_skip {
            self.data.step();
        }
        if self.rne_post_constraint {
            self.data.rne_post_constraint();
        }
        Ok(())
    }
}

fn check_state(
    task: &'static str,
    what: &'static str,
    values: &[f64],
    expected: usize,
) -> Result<(), EnvError> {
    let finite = values.iter().all(|v| v.is_finite());
    if values.len() != expected || !finite {
        return Err(EnvError::BadState { task, what, expected, got: values.len(), finite });
    }
    Ok(())
}
