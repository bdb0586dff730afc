//! Checkpoints: the whole state of a training run, versioned and checksummed.
//!
//! Layout: magic `RWSCKPT\0`, format version `u32`, payload length `u64`, FNV-1a checksum of
//! the payload `u64` (all little-endian), then the payload: [`Checkpoint`] in bincode's
//! standard encoding. Written through a temporary file and a rename, so a crash while writing
//! leaves the previous checkpoint intact.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::actor::ActorState;
use super::episodes::Episodes;
use super::evaluate::EvalResult;
use super::learner::{IntervalStats, LearnerState};
use super::run_dir::write_atomically;
use crate::algo::model::ModelState;
use crate::algo::pool::ImaginaryPool;
use crate::algo::reweight::ReweightState;
use crate::algo::sac::SacState;
use crate::checksum::fnv1a;
use crate::replay::ReplayBuffer;

const MAGIC: &[u8; 8] = b"RWSCKPT\0";
/// The checkpoint format this build writes (and the only one it reads for a pipeline's parts).
pub const CHECKPOINT_VERSION: u32 = 5;
/// The oldest format of a run's `latest.bin` this build reads: format 5 changed only the
/// pipeline learner's part (the learner's state, where it was a whole checkpoint).
const OLDEST_RUN_CHECKPOINT: u32 = 4;
const HEADER: usize = 8 + 4 + 8 + 8;

/// Everything a run needs to continue exactly where it stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Algorithm name.
    pub algo: String,
    /// Task name.
    pub task: String,
    /// Seed.
    pub seed: u64,
    /// Env steps taken.
    pub env_steps: u64,
    /// Training episodes finished.
    pub episodes: u64,
    /// Evaluations run.
    pub evals: u64,
    /// The learner.
    pub sac: SacState<f32>,
    /// The real transitions.
    pub replay: ReplayBuffer,
    /// The actors' episodes in flight, in id order.
    pub actors: Vec<ActorState>,
    /// Every actor's episode in flight.
    pub episodes_in_flight: Episodes,
    /// Metric sums since the last `train.jsonl` row.
    pub interval: IntervalStats,
    /// The newest evaluation.
    pub last_eval: Option<EvalResult>,
    /// The best evaluation mean so far.
    pub best_eval_mean: f64,
    /// The ensemble, the imaginary pool and the weight network (PE-SAC, ReW-PE-SAC).
    pub model_based: Option<ModelBasedState>,
    /// Wall-clock seconds of training so far.
    pub wall_s: f64,
    /// Byte length of every metrics stream at this checkpoint (resume truncates to it).
    pub metrics_bytes: Vec<(String, u64)>,
}

/// What a checkpoint holds of the model-based part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelBasedState {
    /// The ensemble (the model-trainer's).
    pub model: ModelState,
    /// The imaginary pool (the learner's).
    pub pool: ImaginaryPool,
    /// Fits so far.
    pub fits: u64,
    /// The weight network (weight-meta's; ReW-PE-SAC with `reweight.learn`).
    pub reweight: Option<ReweightState>,
}

impl Checkpoint {
    /// The single process's checkpoint from its roles' states: the learner's, the actors',
    /// and the model-trainer's ensemble with its fits and weight-meta's weight network.
    pub fn compose(
        learner: LearnerState,
        actors: Vec<ActorState>,
        model: Option<(ModelState, u64)>,
        reweight: Option<ReweightState>,
    ) -> Self {
        let model_based = match (model, learner.pool) {
            (Some((model, fits)), Some(pool)) => {
                Some(ModelBasedState { model, pool, fits, reweight })
            }
            _ => None,
        };
        Self {
            algo: learner.algo,
            task: learner.task,
            seed: learner.seed,
            env_steps: learner.env_steps,
            episodes: learner.episodes,
            evals: learner.evals,
            sac: learner.sac,
            replay: learner.replay,
            actors,
            episodes_in_flight: learner.episodes_in_flight,
            interval: learner.interval,
            last_eval: learner.last_eval,
            best_eval_mean: learner.best_eval_mean,
            model_based,
            wall_s: learner.wall_s,
            metrics_bytes: learner.metrics_bytes,
        }
    }

    /// The roles' states again: the learner's (its replica of the weight network is
    /// weight-meta's), the actors', and the ensemble with its fits.
    pub fn into_roles(self) -> (LearnerState, Vec<ActorState>, Option<(ModelState, u64)>) {
        let (pool, reweight, model) = match self.model_based {
            Some(m) => (Some(m.pool), m.reweight, Some((m.model, m.fits))),
            None => (None, None, None),
        };
        let learner = LearnerState {
            algo: self.algo,
            task: self.task,
            seed: self.seed,
            env_steps: self.env_steps,
            episodes: self.episodes,
            evals: self.evals,
            sac: self.sac,
            replay: self.replay,
            episodes_in_flight: self.episodes_in_flight,
            interval: self.interval,
            last_eval: self.last_eval,
            best_eval_mean: self.best_eval_mean,
            pool,
            reweight,
            wall_s: self.wall_s,
            metrics_bytes: self.metrics_bytes,
        };
        (learner, self.actors, model)
    }
}

/// Why a checkpoint could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read.
    #[error("cannot read checkpoint {}: {error}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        // Not `source`: the message says it, and a chain printer would say it twice.
        error: std::io::Error,
    },
    /// Not a rewsac checkpoint, or cut short.
    #[error("{} is not a complete rewsac checkpoint ({reason})", path.display())]
    NotACheckpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Another format version.
    #[error("{} is checkpoint format version {found}; this build reads {}", path.display(), readable(*oldest))]
    Version {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: u32,
        /// The oldest version this build reads for such a file.
        oldest: u32,
    },
    /// The payload was altered.
    #[error("{} is corrupted: checksum {found:#018x} in the header, {computed:#018x} computed", path.display())]
    Checksum {
        /// The file.
        path: PathBuf,
        /// Header value.
        found: u64,
        /// Payload value.
        computed: u64,
    },
    /// The payload does not decode.
    #[error("{} does not decode: {message}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
}

impl Checkpoint {
    /// Writes the checkpoint to `path` (atomically).
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        save_framed(self, path)
    }

    /// Reads and checks a checkpoint.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        decode(path, &read_framed_since(path, OLDEST_RUN_CHECKPOINT)?)
    }
}

/// Writes `value` to `path` (atomically) in the checkpoint format: the header, then its
/// bincode. Also a pipeline process's part of a checkpoint.
pub fn save_framed<T: Serialize>(value: &T, path: &Path) -> anyhow::Result<()> {
    let payload = bincode::serde::encode_to_vec(value, bincode::config::standard())?;
    let mut bytes = Vec::with_capacity(HEADER + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&fnv1a(&payload).to_le_bytes());
    bytes.extend_from_slice(&payload);
    write_atomically(path, &bytes)
}

/// Reads a file [`save_framed`] wrote and checks its header, length and checksum; returns
/// the whole file, whose payload starts after the header.
///
/// # Errors
/// If it cannot be read, is not in the checkpoint format, is of another version or was
/// altered.
pub fn read_framed(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    read_framed_since(path, CHECKPOINT_VERSION)
}

/// The versions `oldest` to [`CHECKPOINT_VERSION`], in words.
fn readable(oldest: u32) -> String {
    match oldest == CHECKPOINT_VERSION {
        true => format!("version {CHECKPOINT_VERSION}"),
        false => format!("versions {oldest} to {CHECKPOINT_VERSION}"),
    }
}

/// [`read_framed`], accepting the format versions from `oldest` on.
fn read_framed_since(path: &Path, oldest: u32) -> Result<Vec<u8>, CheckpointError> {
    let bytes = std::fs::read(path)
        .map_err(|error| CheckpointError::Read { path: path.to_path_buf(), error })?;
    let not = |reason: String| CheckpointError::NotACheckpoint { path: path.to_path_buf(), reason };
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        return Err(not(format!("{} bytes, no RWSCKPT header", bytes.len())));
    }
    let word = |at: usize, n: usize| -> u64 {
        bytes[at..at + n].iter().rev().fold(0, |v, &b| v << 8 | u64::from(b))
    };
    let version = word(8, 4) as u32;
    if !(oldest..=CHECKPOINT_VERSION).contains(&version) {
        return Err(CheckpointError::Version { path: path.to_path_buf(), found: version, oldest });
    }
    let (len, found) = (word(12, 8), word(20, 8));
    let payload = &bytes[HEADER..];
    if payload.len() as u64 != len {
        return Err(not(format!("payload is {} bytes, the header says {len}", payload.len())));
    }
    let computed = fnv1a(payload);
    if computed != found {
        return Err(CheckpointError::Checksum { path: path.to_path_buf(), found, computed });
    }
    Ok(bytes)
}

/// Reads and checks a file [`save_framed`] wrote ([`read_framed`]) and decodes it.
///
/// # Errors
/// If it cannot be read, is not in the checkpoint format, is of another version, was altered,
/// or does not decode as a `T`.
pub fn load_framed<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, CheckpointError> {
    decode(path, &read_framed(path)?)
}

/// The payload of `bytes`, a file [`read_framed`] checked, as a `T`.
fn decode<T: serde::de::DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<T, CheckpointError> {
    let (value, _) =
        bincode::serde::decode_from_slice(&bytes[HEADER..], bincode::config::standard()).map_err(
            |e| CheckpointError::Decode { path: path.to_path_buf(), message: e.to_string() },
        )?;
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::{CHECKPOINT_VERSION, read_framed, read_framed_since, save_framed};

    /// A framed file at `path` whose header names format `version`.
    fn framed_as(version: u32, path: &std::path::Path) {
        save_framed(&(7u64, "part".to_string()), path).unwrap();
        let mut bytes = std::fs::read(path).unwrap();
        bytes[8..12].copy_from_slice(&version.to_le_bytes());
        std::fs::write(path, bytes).unwrap();
    }

    #[test]
    fn a_part_must_be_of_this_format_and_a_run_checkpoint_may_be_of_the_one_before() {
        let dir = std::env::temp_dir().join(format!("rewsac-framed-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("part.bin");
        assert_eq!(CHECKPOINT_VERSION, 5);
        framed_as(4, &path);
        let refused = read_framed(&path).unwrap_err().to_string();
        assert!(refused.ends_with("is checkpoint format version 4; this build reads version 5"));
        assert!(read_framed_since(&path, 4).is_ok(), "a version-4 latest.bin still loads");
        framed_as(3, &path);
        let refused = read_framed_since(&path, 4).unwrap_err().to_string();
        assert!(refused.ends_with("version 3; this build reads versions 4 to 5"), "{refused}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
