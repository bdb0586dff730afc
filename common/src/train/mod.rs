//! The roles of Algorithm 1, one type each with one method per iteration, and the
//! single-process trainer, their composition, writing the run directory of
//! docs/design.md §7; the pipeline's processes run the same roles one each.
//!
//! - The roles: [`actor::Actor`] (an actor's env steps, into a [`real_batch`]),
//!   [`model_trainer::ModelTrainer`] (the ensemble's fit and the rollouts, through
//!   [`imagination`]), [`weight_meta::WeightMeta`] (the meta step) and [`learner::Learner`]
//!   (the replay buffer, the pool and the weighted updates of [`imaginary_learner`], the
//!   metrics); [`schedule::Due`]: what falls due in an iteration, which every role asks.
//! - [`Trainer`]: the roles composed in one process; [`train`]: its loop.
//! - [`RunDir`]: the directory layout, `config.toml`, metrics streams, `summary.json`.
//! - [`Checkpoint`]: everything a run needs to continue bit-exactly (`--resume`).
//! - [`evaluate()`]: deterministic evaluation episodes; [`episodes`]: returns followed from
//!   the rows.
//! - [`diagnostics`]: the weights' metrics rows (quantiles, by depth, probes).
//! - [`resources`]: a run's cost per checkpoint: env steps/s, fit share, memory, checkpoint size.
//! - [`tensorboard`]: every metrics stream as TensorBoard scalars, in `RUN_DIR/tensorboard/`.
//! - [`trace`]: SAC's loop with every draw written down, for lockstep comparisons with a
//!   reference implementation.
//!
//! Every random draw comes from a stream keyed by the run's seed and a counter — the env step
//! for actions, the episode for resets, the update for minibatches and noise — so a resumed
//! run draws exactly what the uninterrupted run would have, without storing generator state.

pub mod actor;
mod checkpoint;
pub mod diagnostics;
pub mod episodes;
mod evaluate;
pub mod footprint;
pub mod imaginary_learner;
pub mod imagination;
pub mod learner;
mod metric_streams;
mod metrics;
pub mod model_trainer;
pub mod real_batch;
pub mod resources;
mod run_dir;
mod sac_step;
pub mod schedule;
pub mod segments;
pub mod tensorboard;
pub mod trace;
mod trainer;
pub mod weight_meta;

pub use checkpoint::{
    CHECKPOINT_VERSION, Checkpoint, CheckpointError, ModelBasedState, load_framed, read_framed,
    save_framed,
};
pub use evaluate::{CriticCheck, EvalResult, evaluate};
pub use metrics::MetricsWriter;
pub use run_dir::{ParamChecksums, RunDir, RunLock, Summary, checksum_hex, write_atomically};
pub use trainer::{Outcome, Progress, TrainOptions, Trainer, train};
