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
    let mut all: Vec<(String, Footprint)> = (0..config.pipeline.actors)
        .map(|i| (format!("actor-{i}"), footprint(config, obs, act, Holder::Actor)))
        .collect();
    if config.run.algo.is_model_based() {
        all.push(("model-trainer".into(), footprint(config, obs, act, Holder::ModelTrainer)));
    }
    if rewsac_common::train::schedule::learns_weights(config) {
        all.push(("weight-meta".into(), footprint(config, obs, act, Holder::WeightMeta)));
    }
    all.push(("learner".into(), footprint(config, obs, act, Holder::Learner)));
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
