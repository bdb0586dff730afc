//! The learning algorithms, as plain functions over flat parameter vectors (no IPC): the
//! process crates and the single-process trainer are loops around them.
//!
//! - [`sac`]: soft actor–critic, the model-free baseline and the inner learner of PE-SAC and
//!   ReW-PE-SAC; its losses take per-sample weights.

pub mod imagine;
pub mod model;
pub mod pool;
pub mod sac;
