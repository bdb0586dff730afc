//! The learning algorithms, as plain functions over flat parameter vectors (no IPC): the
//! process crates and the single-process trainer are loops around them.
//!
//! - [`sac`]: soft actor–critic, the model-free baseline and the inner learner of PE-SAC and
//!   ReW-PE-SAC; its losses take per-sample weights.
//! - [`model`]: the bootstrapped ensemble of Gaussian MLPs (the dynamics model).
//! - [`imagine`]: imaginary transition sets by trajectory sampling through the ensemble.
//! - [`pool`]: the imaginary pool the learner samples weighted transitions from.
//! - [`reweight`]: the weight network and its meta step (ReW-PE-SAC).

pub mod imagine;
pub mod model;
pub mod pool;
pub mod reweight;
pub mod sac;
