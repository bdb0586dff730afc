//! Errors of the task layer; each message names what is wrong and how to fix it.

use std::path::PathBuf;

/// What can go wrong when making, resetting or stepping a task.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// [`crate::env::make_task`] got a name that is not registered.
    #[error("unknown task '{name}'; valid tasks: {}", valid.join(", "))]
    UnknownTask {
        /// The name asked for.
        name: String,
        /// Every registered name.
        valid: Vec<&'static str>,
    },
    /// The MJCF assets (or one file of them) are not where they should be.
    #[error("MuJoCo asset '{}' not found; run deploy/setup.sh (or set REWSAC_MUJOCO_ASSETS to the folder holding Gymnasium's MJCF files)", path.display())]
    MissingAsset {
        /// The file looked for.
        path: PathBuf,
    },
    /// MuJoCo refused the model file.
    #[error("MuJoCo could not load '{}': {message}", path.display())]
    ModelLoad {
        /// The MJCF file.
        path: PathBuf,
        /// MuJoCo's own message.
        message: String,
    },
    /// [`crate::env::Task::step`] got an action of the wrong length.
    #[error("task {task}: action has {got} components, expected {expected}")]
    ActionLength {
        /// Task name.
        task: &'static str,
        /// `act_dim` of the task.
        expected: usize,
        /// Length passed.
        got: usize,
    },
    /// [`crate::env::Task::step`] got a NaN or infinite action component.
    #[error("task {task}: action[{index}] = {value} is not finite; actions must be finite numbers")]
    NonFiniteAction {
        /// Task name.
        task: &'static str,
        /// Position of the first bad component.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// [`crate::env::Task::reset_to`] got a state of the wrong size or with non-finite values.
    #[error("task {task}: {what} must have {expected} finite values, got {got} (finite: {finite})")]
    BadState {
        /// Task name.
        task: &'static str,
        /// `"qpos"` or `"qvel"`.
        what: &'static str,
        /// `nq` or `nv` of the model.
        expected: usize,
        /// Length passed.
        got: usize,
        /// Whether every value passed was finite.
        finite: bool,
    },
    /// [`crate::env::Task::restore_state`] got the state of another task (or MuJoCo refused it).
    #[error(
        "task {task}: cannot restore a saved state of '{saved}'; a checkpoint restores only into the task it was saved from"
    )]
    StateMismatch {
        /// Task restored into.
        task: &'static str,
        /// What the saved state says (its task name, or MuJoCo's refusal).
        saved: String,
    },
}
