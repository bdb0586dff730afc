//! The [`Task`] trait: what learning code sees of an environment.

use rand::Rng;

use super::EnvError;

/// Static facts about a task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    /// Registry name, e.g. `"Hopper"` (the paper's task) or `"Hopper-v5"` (Gymnasium's).
    pub name: &'static str,
    /// MJCF file inside the assets folder.
    pub xml: &'static str,
    /// Length of the observation vector.
    pub obs_dim: usize,
    /// Length of the action vector (number of actuators).
    pub act_dim: usize,
    /// Lower action bounds (the actuators' `ctrlrange`); `step` clips to them.
    pub action_low: Vec<f64>,
    /// Upper action bounds (the actuators' `ctrlrange`); `step` clips to them.
    pub action_high: Vec<f64>,
    /// Episode length: `step` reports `truncated` once this many steps were taken since reset.
    pub horizon: usize,
    /// MuJoCo steps per environment step.
    pub frame_skip: usize,
    /// Simulated seconds per environment step (`timestep · frame_skip`).
    pub dt: f64,
    /// Whether `step` computes its reward and termination with [`Task::reward`] and
    /// [`Task::is_terminal`] on its own observations (so a model-based learner that predicts
    /// observations gets the true reward).
    pub model_functions_exact: bool,
}

impl TaskSpec {
    /// Maps a policy's action in `[−1, 1]^A` affinely onto the bounds:
    /// `low + (u + 1)/2 · (high − low)` (what SB3 and CleanRL do for a tanh policy).
    pub fn action_from_unit(&self, unit: &[f32], out: &mut [f64]) {
        for (i, (o, &u)) in out.iter_mut().zip(unit).enumerate() {
            let (lo, hi) = (self.action_low[i], self.action_high[i]);
            *o = lo + (f64::from(u) + 1.0) * 0.5 * (hi - lo);
        }
    }
}

/// What one [`Task::step`] returns besides the new observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Reward of the transition.
    pub reward: f64,
    /// The episode ended in a terminal state (no bootstrapping through it).
    pub terminated: bool,
    /// The episode hit the task's horizon (bootstrapping continues through it).
    pub truncated: bool,
}

/// A reinforcement-learning task on MuJoCo physics.
///
/// `step` validates the action (length, finiteness), clips it to the actuators' `ctrlrange`,
/// writes it to `ctrl` as f64 and advances the physics by `frame_skip` MuJoCo steps. After
/// `terminated` or `truncated` the caller resets; stepping on is allowed (the physics continues)
/// but is no longer an episode of the task.
pub trait Task: Send {
    /// Dimensions, bounds and horizon.
    fn spec(&self) -> &TaskSpec;

    /// Starts an episode from the task's initial state plus its reset noise, drawn from `rng`;
    /// returns the first observation.
    fn reset(&mut self, rng: &mut dyn Rng) -> &[f64];

    /// Starts an episode from the given joint positions and velocities (as Gymnasium's
    /// `reset()` followed by `set_state(qpos, qvel)`); returns the first observation.
    fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<&[f64], EnvError>;

    /// Applies `action` for one environment step. The new observation is [`Task::observation`].
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError>;

    /// The current observation.
    fn observation(&self) -> &[f64];

    /// The current observation as f32, the precision of the learning code.
    fn observation_f32(&self, out: &mut [f32]) {
        for (o, &x) in out.iter_mut().zip(self.observation()) {
            *o = x as f32;
        }
    }

    /// The task's reward `r(s, a, s')` on observations (`a` as applied, i.e. within bounds).
    fn reward(&self, s: &[f64], a: &[f64], s_next: &[f64]) -> f64;

    /// The task's termination `done(s')` on an observation.
    fn is_terminal(&self, s_next: &[f64]) -> bool;

    /// Joint positions of the simulation (`qpos`, length `nq`).
    fn qpos(&self) -> &[f64];

    /// Joint velocities of the simulation (`qvel`, length `nv`).
    fn qvel(&self) -> &[f64];

    /// Environment steps taken since the last reset.
    fn elapsed_steps(&self) -> usize;

    /// Everything needed to continue the current episode bit-exactly elsewhere (a checkpoint).
    fn save_state(&self) -> TaskState;

    /// Continues from a [`Task::save_state`] of the same task.
    fn restore_state(&mut self, state: &TaskState) -> Result<(), EnvError>;
}

/// A task's episode in flight: MuJoCo's integration state (time, `qpos`, `qvel`, actuator
/// state, warm start, controls — `mjSTATE_INTEGRATION`), the observation, the step count, and
/// what the next reward needs from before the step (Gymnasium reads body positions that the
/// last physics step computed, which the integration state alone does not determine).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskState {
    /// The task's name.
    pub task: String,
    /// `mj_getState(mjSTATE_INTEGRATION)`.
    pub physics: Vec<f64>,
    /// The current observation.
    pub observation: Vec<f64>,
    /// Steps since the last reset.
    pub elapsed_steps: usize,
    /// The pre-step quantity of the reward (e.g. `x_position_before`).
    pub before_step: f64,
}
