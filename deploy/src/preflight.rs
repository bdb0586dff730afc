//! The resource preflight of the commands that start runs: the memory a run's processes will
//! take ([`rewsac_common::train::footprint`]) against what this machine gives, and a pipeline
//! run's shared memory ([`rewsac_common::pipeline::shared_memory`]) against `/dev/shm`, before
//! any of it is allocated or any process starts.

use rewsac_common::config::Config;
use rewsac_common::env::make_task;
use rewsac_common::pipeline::shared_memory::{self, SharedMemorySpace};
use rewsac_common::train::footprint::{Footprint, Holder, MachineMemory, check, footprint};

/// The footprints of `config`'s run: one process for `rewsac train`, or each pipeline process.
///
/// # Errors
/// If the task cannot be built (its sizes come from it).
pub fn footprints(config: &Config, pipeline: bool) -> anyhow::Result<Vec<(String, Footprint)>> {
    let (obs, act) = task_dims(config)?;
    if !pipeline {
        return Ok(vec![("train".into(), footprint(config, obs, act, Holder::SingleProcess))]);
    }
    let holder = |name: &str| match name {
        "model-trainer" => Holder::ModelTrainer,
        "weight-meta" => Holder::WeightMeta,
        "learner" => Holder::Learner,
        _ => Holder::Actor,
    };
    let all = (crate::launch::pipeline_processes(config, 1).into_iter())
        .map(|p| {
            let f = footprint(config, obs, act, holder(&p.name));
            (p.name, f)
        })
        .collect();
    Ok(all)
}

/// The footprint of `rewsac eval` on `config`'s run: SAC's networks.
///
/// # Errors
/// If the task cannot be built.
pub fn evaluation(config: &Config) -> anyhow::Result<Vec<(String, Footprint)>> {
    let (obs, act) = task_dims(config)?;
    Ok(vec![("eval".into(), footprint(config, obs, act, Holder::Evaluator))])
}

/// Checks that `runs` (each a run's processes, all running at once) fit in this machine's
/// memory; `what` names them in the error.
///
/// # Errors
/// With the memory needed and available, the largest parts and the key to change.
pub fn check_runs(what: &str, runs: &[Vec<(String, Footprint)>]) -> anyhow::Result<()> {
    let Some(machine) = MachineMemory::here() else { return Ok(()) };
    let all: Vec<(&str, Footprint)> =
        runs.iter().flatten().map(|(name, f)| (name.as_str(), f.clone())).collect();
    check(&all, &machine).map_err(|e| anyhow::anyhow!("{what}: {e}"))
}

/// Checks that the services of `config`'s pipeline run fit in `/dev/shm`'s free space, and
/// returns the bytes they take; `what` names the run in the error.
///
/// # Errors
/// If the task cannot be built, or with the shared memory needed and free, the largest
/// services and their keys.
pub fn check_shared_memory(what: &str, config: &Config) -> anyhow::Result<u128> {
    let (obs, act) = task_dims(config)?;
    let plan = crate::launch::pipeline_processes(config, 1);
    let names: Vec<&str> = plan.iter().map(|p| p.name.as_str()).collect();
    let services = shared_memory::run_services(config, obs, act, &names);
    if let Some(space) = SharedMemorySpace::dev_shm() {
        shared_memory::check(&services, space).map_err(|e| anyhow::anyhow!("{what}: {e}"))?;
    }
    Ok(services.iter().map(|s| s.bytes).sum())
}

/// The state and action widths of `config`'s task, which size every array.
fn task_dims(config: &Config) -> anyhow::Result<(usize, usize)> {
    let task = make_task(&config.run.task)?;
    Ok((task.spec().obs_dim, task.spec().act_dim))
}
