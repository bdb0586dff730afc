//! rewsac's library: everything the processes run, as plain functions testable without IPC.
//!
//! - [`env`](mod@env): MuJoCo tasks (the paper's six, Gymnasium v5) behind the [`env::Task`] trait.
//! - [`nn`]: networks on flat parameter vectors with hand-written gradients, optimisers, snapshots.
//! - [`par`]: a second thread that spins for work, for hand-offs within one update.
//! - [`process`]: what the pipeline process binaries share.
//! - [`rng`]: seeded random streams per role.

#![warn(missing_docs)]

pub mod algo;
pub mod config;
pub mod env;
pub mod nn;
pub mod par;
pub mod process;
pub mod replay;
pub mod rng;
pub mod train;
