//! ReW-PE-SAC's contribution (docs/design.md §3, the paper's Eq. 1–6): a weight network that scores
//! every imaginary transition set, trained by a meta-gradient so that training on the
//! reweighted imaginary sets lowers SAC's losses on real data.
//!
//! - [`features`]: the running per-dimension standardisation of the network's input.
//! - [`weight_net`]: the GRU → linear → sigmoid network over the depths of a rollout.
//! - [`meta`]: `J_meta(θ'(w))` and `∂J_meta/∂w` by per-set gradient dot products.
//! - [`meta_stats`]: what a meta step measured, the meta sets' weights and features among it.
//! - [`reweighter`]: the whole chain of a meta step, and the learner that owns `θ_w`.

pub mod features;
pub mod meta;
pub mod meta_stats;
pub mod reweighter;
pub mod weight_net;

pub use features::RunningStandardizer;
pub use meta::{MetaNoise, MetaObjective, MetaParams, MetaSets, MetaWorkspace, meta_gradient};
pub use meta_stats::MetaStats;
pub use reweighter::{ChainWorkspace, ReweightState, Reweighter, weight_net_gradient};
pub use weight_net::{SetGrid, SetGridError, WeightCache, WeightNet};
