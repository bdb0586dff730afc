//! The resource preflight of the commands that start runs: the memory a run's processes will
//! take ([`rewsac_common::train::footprint`]) against what this machine gives, before any of
//! it is allocated or any process starts.

use rewsac_common::config::Config;
use rewsac_common::env::make_task;
use rewsac_common::train::footprint::{Footprint, Holder, MachineMemory, check, footprint};

/// The footprints of `config`'s run: one process for `rewsac train`, or each pipeline process.
///
/// # Errors
/// If the task cannot be built (its sizes come from it).
pub fn footprints(config: &Config, pipeline: bool) -> anyhow::Result<Vec<(String, Footprint)>> {
    let task = make_task(&config.run.task)?;
    let (obs, act) = (task.spec().obs_dim, task.spec().act_dim);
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
    let task = make_task(&config.run.task)?;
    let (obs, act) = (task.spec().obs_dim, task.spec().act_dim);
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
