//! Weight-meta's phase of Algorithm 1: the meta step of the weight network (docs/design.md §3,
//! paper Eq. 1–5) on the iteration's meta sets and `N_v` real transitions.

use crate::algo::imagine::TransitionSets;
use crate::algo::reweight::{MetaStats, Reweighter};
use crate::algo::sac::Sac;
use crate::config::Config;
use crate::nn::with_gemm_threads;
use crate::replay::{Batch, ReplayBuffer};
use crate::rng::{Role, stream};

/// One meta step of `reweighter` against the critics and policy of `sac`: `N_v =
/// reweight.meta_batch` real transitions into `real`, then the step on `meta_sets`, its noise
/// from the weight-meta stream of `env_step`.
///
/// # Errors
/// If the replay buffer is empty or the sets do not describe whole rollouts.
pub fn meta_step(
    reweighter: &mut Reweighter,
    config: &Config,
    env_step: u64,
    replay: &ReplayBuffer,
    sac: &Sac<f32>,
    meta_sets: &TransitionSets,
    real: &mut Batch,
) -> anyhow::Result<MetaStats> {
    let mut rng = stream(config.run.seed, Role::WeightMeta, env_step);
    replay.sample(config.reweight.meta_batch, &mut rng, real)?;
    let stats = with_gemm_threads(config.sac.threads, || {
        reweighter.meta_step(sac, meta_sets, real, &mut rng)
    })?;
    Ok(stats)
}
