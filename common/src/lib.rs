//! rewsac's library: everything the processes run, as plain functions testable without IPC.
//!
//! - [`algo`]: SAC, the dynamics ensemble, imaginary transition sets and their pool.
//! - [`checksum`]: FNV-1a over bytes and a fast hash over `f32` bits.
//! - [`config`]: run configs: presets, overrides, validation with errors that name the key.
//! - [`env`](mod@env): MuJoCo tasks (the paper's six, Gymnasium v5) behind the [`env::Task`] trait.
//! - [`ipc`]: the pipeline's iceoryx2 services, checked frames, deadlines.
//! - [`nn`]: networks on flat parameter vectors with hand-written gradients, optimisers, snapshots.
//! - [`par`]: a second thread that spins for work, for hand-offs within one update.
//! - [`pipeline`]: the payloads of the pipeline's channels.
//! - [`process`]: what the pipeline process binaries share.
//! - [`replay`]: the ring buffer of real transitions, with minibatch and subsequence sampling.
//! - [`rng`]: seeded random streams per role.
//! - [`stats`]: quantiles of metric rows.
//! - [`train`]: the roles of Algorithm 1 and the single-process trainer behind `rewsac train`.

#![warn(missing_docs)]

pub mod algo;
pub mod checksum;
pub mod config;
pub mod env;
pub mod ipc;
pub mod nn;
pub mod par;
pub mod pipeline;
pub mod process;
pub mod replay;
pub mod rng;
pub mod stats;
pub mod train;
