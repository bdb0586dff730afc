//! rewsac's library: everything the processes run, as plain functions testable without IPC.
//!
//! - [`env`]: MuJoCo tasks (the paper's six, Gymnasium v5) behind the [`env::Task`] trait.
//! - [`rng`]: seeded random streams per role.

pub mod env;
pub mod nn;
pub mod rng;
