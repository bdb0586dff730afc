//! A pipeline run's checkpoint, in parts: at the end of every iteration in which
//! `checkpoint.every` falls due, each process writes what it alone holds to
//! `checkpoints/parts/<process>-<iteration>.bin` (the learner its whole trainer state).
//! `rewsac launch --resume` continues from the newest iteration every process reached: in
//! `sync` mode the parts of one iteration together are the single-process run's checkpoint;
//! in `async` mode each process goes on from its own state after that iteration, and the
//! inputs it had taken early are made again.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::algo::model::ModelState;
use crate::algo::reweight::ReweightState;
use crate::algo::sac::SacState;
use crate::config::Config;
use crate::replay::ReplayBuffer;
use crate::train::RunDir;
use crate::train::actor::ActorState;
use crate::train::schedule::crossed;

/// An actor's part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorPart {
    /// Its task and resets.
    pub actor: ActorState,
    /// The policy it acts with.
    pub policy: Vec<f32>,
}

/// The model-trainer's part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelTrainerPart {
    /// Its replay buffer.
    pub replay: ReplayBuffer,
    /// The ensemble.
    pub model: ModelState,
    /// Fits so far.
    pub fits: u64,
    /// The policy it imagines with.
    pub policy: Vec<f32>,
    /// Bytes of `metrics/model.jsonl` written by then.
    pub model_rows: u64,
}

/// Weight-meta's part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeightMetaPart {
    /// Its replay buffer.
    pub replay: ReplayBuffer,
    /// The weight network, its optimiser and statistics.
    pub reweight: ReweightState,
    /// Its copy of the learner's networks.
    pub sac: SacState<f32>,
}

/// Whether the processes write their parts at the end of iteration `iteration`.
pub fn part_due(config: &Config, iteration: u64) -> bool {
    let spi = config.pipeline.steps_per_iteration();
    crossed((iteration + 1) * spi, spi, 0, config.checkpoint.every)
}

fn parts_dir(dir: &RunDir) -> PathBuf {
    dir.checkpoints_dir().join("parts")
}

/// Where `process` keeps its part of iteration `iteration`.
pub fn part_path(dir: &RunDir, process: &str, iteration: u64) -> PathBuf {
    parts_dir(dir).join(format!("{process}-{iteration:09}.bin"))
}

/// The iterations `process` has parts of, oldest first.
fn iterations_of(dir: &RunDir, process: &str) -> Vec<u64> {
    let prefix = format!("{process}-");
    let mut found: Vec<u64> = std::fs::read_dir(parts_dir(dir))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix(&prefix)?.strip_suffix(".bin")?.parse().ok()
        })
        .collect();
    found.sort_unstable();
    found
}

/// How many parts each process keeps: enough to reach back past the slowest process. A
/// producer may run ahead of its consumers by as many iterations as a data channel buffers
/// (actors during the random steps, and the consumers that need nothing from the learner
/// then; in `async` mode the model-trainer), and in `async` mode a snapshot's reader lags its
/// writer by `max_staleness + 1` at most.
fn parts_kept(config: &Config) -> usize {
    let p = &config.pipeline;
    let buffer = crate::ipc::Channel::Real.qos(p.actors, p.max_staleness as usize).buffer as u64;
    let ahead = buffer + p.max_staleness + 1;
    let every = config.checkpoint.every.div_ceil(p.steps_per_iteration()).max(1);
    2 + ahead.div_ceil(every) as usize
}

/// Writes `process`'s part of iteration `iteration` and removes its older parts but those
/// that a slower process may still need.
///
/// # Errors
/// If the part cannot be written.
pub fn save_part<T: Serialize>(
    config: &Config,
    dir: &RunDir,
    process: &str,
    iteration: u64,
    part: &T,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(parts_dir(dir))?;
    crate::train::save_framed(part, &part_path(dir, process, iteration))?;
    let all = iterations_of(dir, process);
    for &old in &all[..all.len().saturating_sub(parts_kept(config))] {
        let _ = std::fs::remove_file(part_path(dir, process, old));
    }
    Ok(())
}

/// The newest iteration of which every one of `processes` has its part.
pub fn latest_complete(dir: &RunDir, processes: &[&str]) -> Option<u64> {
    complete(dir, processes).last().copied()
}

/// The iterations of which every one of `processes` has its part, oldest first.
fn complete(dir: &RunDir, processes: &[&str]) -> Vec<u64> {
    let Some((first, rest)) = processes.split_first() else { return Vec::new() };
    let mut common = iterations_of(dir, first);
    for p in rest {
        let theirs = iterations_of(dir, p);
        common.retain(|i| theirs.contains(i));
    }
    common
}

/// The newest iteration of which every one of `processes` has an intact part (header, length
/// and checksum as written), and why each newer complete iteration was passed over: a part
/// damaged after it was written (a disk error, an edit) costs the iterations since the one
/// before, not the run.
pub fn latest_intact(dir: &RunDir, processes: &[&str]) -> (Option<u64>, Vec<(u64, String)>) {
    let mut passed_over = Vec::new();
    for &iteration in complete(dir, processes).iter().rev() {
        let damaged = processes
            .iter()
            .find_map(|p| crate::train::read_framed(&part_path(dir, p, iteration)).err());
        match damaged {
            None => return (Some(iteration), passed_over),
            Some(e) => passed_over.push((iteration, e.to_string())),
        }
    }
    (None, passed_over)
}
