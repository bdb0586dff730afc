//! The weight-meta role of Algorithm 1: the meta step of the weight network (docs/design.md §3,
//! paper Eq. 1–5) on the iteration's meta sets and `N_v` real transitions, and the statistics
//! of the training rollouts' features. The single process and the weight-meta process both
//! run it; the learner keeps a replica of its weight network for scoring.

use crate::algo::imagine::TransitionSets;
use crate::algo::reweight::{MetaStats, ReweightState, Reweighter};
use crate::algo::sac::Sac;
use crate::config::Config;
use crate::nn::with_gemm_threads;
use crate::replay::{Batch, ReplayBuffer};
use crate::rng::{INITIAL, Role, stream};

use super::schedule::Due;

/// The weight network and the buffer of the meta step's real transitions.
pub struct WeightMeta {
    config: Config,
    reweighter: Reweighter,
    real: Batch,
}

impl WeightMeta {
    /// A fresh weight network for `config`'s task dimensions (from weight-meta's
    /// initialisation stream, as the learner's replica is).
    pub fn new(config: &Config, obs_dim: usize, act_dim: usize) -> Self {
        Self::around(config, initial_reweighter(config, obs_dim, act_dim))
    }

    /// Continues from a checkpoint's weight network.
    ///
    /// # Errors
    /// If `state` does not fit `[reweight]` and the task's dimensions.
    pub fn restore(
        config: &Config,
        obs_dim: usize,
        act_dim: usize,
        state: ReweightState,
    ) -> anyhow::Result<Self> {
        let reweighter = Reweighter::restore(obs_dim, act_dim, &config.reweight, state)
            .map_err(anyhow::Error::msg)?;
        Ok(Self::around(config, reweighter))
    }

    fn around(config: &Config, reweighter: Reweighter) -> Self {
        Self { config: config.clone(), reweighter, real: Batch::default() }
    }

    /// The weight network's state: `θ_w`, its optimiser and the feature statistics.
    pub fn state(&self) -> &ReweightState {
        &self.reweighter.state
    }

    /// Algorithm 1's "training the weight function": when `due.meta`, one meta step against
    /// the critics and policy of `sac` on `meta_sets` (imagined along real action
    /// sequences) and `N_v = reweight.meta_batch` real transitions, its draws from the
    /// weight-meta stream of the iteration's env step; `None` when none is due.
    ///
    /// # Errors
    /// If the replay buffer is empty or the sets do not describe whole rollouts.
    pub fn meta_step(
        &mut self,
        due: &Due,
        replay: &ReplayBuffer,
        sac: &Sac<f32>,
        meta_sets: &TransitionSets,
    ) -> anyhow::Result<Option<MetaStats>> {
        if !due.meta {
            return Ok(None);
        }
        let (config, reweighter) = (&self.config, &mut self.reweighter);
        let mut rng = stream(config.run.seed, Role::WeightMeta, due.env_steps);
        replay.sample(config.reweight.meta_batch, &mut rng, &mut self.real)?;
        let real = &self.real;
        let stats = with_gemm_threads(config.sac.threads, || {
            reweighter.meta_step(sac, meta_sets, real, &mut rng)
        })?;
        Ok(Some(stats))
    }

    /// The iteration's training rollouts: their features join the statistics, as they join
    /// the learner's replica.
    pub fn observe(&mut self, train: &TransitionSets) {
        self.reweighter.observe(train);
    }
}

/// The weight network of a fresh run: `θ_w` from weight-meta's initialisation stream.
pub fn initial_reweighter(config: &Config, obs_dim: usize, act_dim: usize) -> Reweighter {
    let mut rng = stream(config.run.seed, Role::WeightMeta, INITIAL);
    Reweighter::new(obs_dim, act_dim, &config.reweight, &mut rng)
}
