//! Tasks by name.

use super::gymnasium::{
    AntV5, HalfCheetahV5, HopperV5, HumanoidV5, InvertedPendulumV5, SwimmerV5, Walker2dV5,
};
use super::mujoco_task::{Definition, MujocoTask};
use super::paper::{Ant, HalfCheetah, Hopper, SlimHumanoid, Swimmer, Walker2d};
use super::{EnvError, Task};

type Constructor = fn() -> Result<Box<dyn Task>, EnvError>;

fn boxed<D: Definition>(definition: D) -> Result<Box<dyn Task>, EnvError> {
    Ok(Box::new(MujocoTask::new(definition)?))
}

/// Every task: the paper's six first, then Gymnasium's v5 tasks.
const REGISTRY: &[(&str, &str, Constructor)] = &[
    ("HalfCheetah", "paper", || boxed(HalfCheetah)),
    ("Walker2d", "paper", || boxed(Walker2d)),
    ("Hopper", "paper", || boxed(Hopper)),
    ("Swimmer", "paper", || boxed(Swimmer)),
    ("Ant", "paper", || boxed(Ant)),
    ("SlimHumanoid", "paper", || boxed(SlimHumanoid)),
    ("HalfCheetah-v5", "gymnasium", || boxed(HalfCheetahV5)),
    ("Hopper-v5", "gymnasium", || boxed(HopperV5)),
    ("Walker2d-v5", "gymnasium", || boxed(Walker2dV5)),
    ("Ant-v5", "gymnasium", || boxed(AntV5)),
    ("Swimmer-v5", "gymnasium", || boxed(SwimmerV5)),
    ("Humanoid-v5", "gymnasium", || boxed(HumanoidV5)),
    ("InvertedPendulum-v5", "gymnasium", || boxed(InvertedPendulumV5)),
];

/// All registered task names, in a fixed order.
pub fn task_names() -> Vec<&'static str> {
    REGISTRY.iter().map(|(name, _, _)| *name).collect()
}

/// Makes the task called `name` (case-sensitive), in its initial state.
///
/// # Errors
/// [`EnvError::UnknownTask`] listing the valid names; [`EnvError::MissingAsset`] when
/// `deploy/setup.sh` has not been run; [`EnvError::ModelLoad`] if MuJoCo rejects the file.
pub fn make_task(name: &str) -> Result<Box<dyn Task>, EnvError> {
    match REGISTRY.iter().find(|(n, _, _)| *n == name) {
        Some((_, _, make)) => make(),
        None => Err(EnvError::UnknownTask { name: name.to_string(), valid: task_names() }),
    }
}

/// A line of `rewsac tasks`: a task's name, family and dimensions.
#[derive(Debug, Clone)]
pub struct TaskInfo {
    /// Registry name.
    pub name: &'static str,
    /// `"paper"` or `"gymnasium"`.
    pub family: &'static str,
    /// The full spec, read from the loaded model.
    pub spec: super::TaskSpec,
}

/// Loads every task once and reports its spec.
pub fn task_infos() -> Result<Vec<TaskInfo>, EnvError> {
    REGISTRY
        .iter()
        .map(|(name, family, make)| Ok(TaskInfo { name, family, spec: make()?.spec().clone() }))
        .collect()
}
