//! MuJoCo tasks: the paper's six benchmark tasks and Gymnasium v5 tasks.
//!
//! Every task implements [`Task`]: dimensions and action bounds ([`TaskSpec`]), a seeded
//! [`Task::reset`], and [`Task::step`], which returns the reward and the terminated/truncated
//! flags; the observation is read with [`Task::observation`]. Physics and observations are f64;
//! learning code takes them as f32 through [`Task::observation_f32`].
//!
//! The model-based algorithms also need the task's own reward and termination as pure functions
//! of observations, [`Task::reward`] `r(s, a, s')` and [`Task::is_terminal`] `done(s')`. For the
//! paper's tasks (and `InvertedPendulum-v5`) `step` computes its reward and termination with
//! exactly these functions ([`TaskSpec::model_functions_exact`]). The other Gymnasium v5 tasks
//! reward a finite-difference velocity of a position their observation leaves out, so their
//! `step` follows Gymnasium bit for bit and their `reward` is the observation-level formula (the
//! end-of-step velocity in its place); see [`gymnasium`].
//!
//! Tasks are made by name with [`make_task`]; [`task_names`] lists them.
//!
//! ```no_run
//! use rand::SeedableRng;
//! let mut task = rewsac_common::env::make_task("Hopper")?;
//! let mut rng = rand::rngs::StdRng::seed_from_u64(7);
//! task.reset(&mut rng);
//! let action = vec![0.0; task.spec().act_dim];
//! let step = task.step(&action)?;
//! assert!(step.reward.is_finite());
//! # Ok::<(), rewsac_common::env::EnvError>(())
//! ```

mod assets;
mod error;
pub mod gymnasium;
mod mujoco_log;
mod mujoco_task;
pub mod numpy_sum;
pub mod paper;
mod registry;
mod simulation;
mod task;

pub use assets::assets_dir;
pub use error::EnvError;
pub use registry::{TaskInfo, make_task, task_infos, task_names};
pub use task::{Step, Task, TaskSpec, TaskState};

/// The version of the MuJoCo library this build runs (`"3.17.0"`), for a report's provenance.
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}
