//! The weight network's learner: its parameters, optimiser and feature statistics, the
//! chain of one meta step (weights → `J_meta` → `∂J_meta/∂θ_w`, Algorithm 1's "training the
//! weight function" block) and the scoring of sets with the newest `θ_w`.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::features::RunningStandardizer;
use super::meta::{MetaNoise, MetaObjective, MetaParams, MetaSets, MetaWorkspace, meta_gradient};
use super::meta_stats::{MetaStats, SpreadScratch, weight_and_feature_spread};
use super::weight_net::{SetGrid, SetGridError, WeightCache, WeightNet};
use crate::algo::imagine::TransitionSets;
use crate::algo::pool::SetScorer;
use crate::algo::sac::{Sac, SacBatch, SacNets, normal_noise};
use crate::config::{ReweightConfig, WeightOptimizer};
use crate::nn::{Adam, AdamConfig, Scalar};
use crate::replay::Batch;

/// Buffers of [`weight_net_gradient`].
#[derive(Debug, Clone, Default)]
pub struct ChainWorkspace<T> {
    cache: WeightCache<T>,
    /// The sets' weights of the last call.
    pub weights: Vec<T>,
    /// `w_i ∂J_meta/∂w_i` of the last call.
    pub log_weight_grad: Vec<T>,
    d_logits: Vec<T>,
    meta: MetaWorkspace<T>,
}

/// One meta step's whole chain (docs/design.md §3): the weights `w = σ(net(x; θ_w))` of the sets
/// on `grid` from their standardised features `x`, `J_meta(θ'(w))`, and `∂J_meta/∂θ_w` into
/// `g` by Eq. 5 and backpropagation through the weight network. The weights and
/// `w_i ∂J_meta/∂w_i` stay in `ws`.
#[allow(clippy::too_many_arguments)]
pub fn weight_net_gradient<T: Scalar>(
    net: &WeightNet,
    theta_w: &[T],
    x: &[T],
    grid: &SetGrid,
    nets: &SacNets,
    params: &MetaParams<'_, T>,
    sets: &MetaSets<'_, T>,
    real: &SacBatch<'_, T>,
    noise: &MetaNoise<'_, T>,
    ws: &mut ChainWorkspace<T>,
    g: &mut [T],
) -> MetaObjective<T> {
    let n = grid.len();
    ws.weights.resize(n, T::zero());
    net.forward(theta_w, x, grid, &mut ws.cache, &mut ws.weights);
    ws.log_weight_grad.resize(n, T::zero());
    let objective = meta_gradient(
        nets,
        params,
        sets,
        real,
        noise,
        &ws.weights,
        &mut ws.meta,
        &mut ws.log_weight_grad,
    );
    // ∂J/∂z_i = σ'(z_i) ∂J/∂w_i = (1 − w_i) · w_i ∂J/∂w_i.
    ws.d_logits.clear();
    ws.d_logits
        .extend(ws.weights.iter().zip(&ws.log_weight_grad).map(|(&w, &d)| (T::one() - w) * d));
    net.backward(theta_w, grid, &mut ws.cache, &ws.d_logits, g);
    objective
}

/// Everything of the weight learner a checkpoint holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReweightState {
    /// `θ_w`.
    pub theta_w: Vec<f32>,
    /// Adam of `θ_w` (learning rate `μ_w`); its moments stay at zero under
    /// `reweight.optimizer = "sgd"`.
    pub adam: Adam<f32>,
    /// Running statistics of the features.
    pub features: RunningStandardizer,
    /// Meta steps taken.
    pub meta_steps: u64,
    /// Bumped by every change of `θ_w` or the statistics: weights computed at an older
    /// version are stale ([`SetScorer::version`]).
    pub version: u64,
}

impl ReweightState {
    /// Takes what a weights snapshot carries from `other` — `θ_w`, the feature statistics, the
    /// meta steps and the version — reusing its buffers; the optimiser stays (only
    /// weight-meta steps it).
    pub fn copy_snapshot_from(&mut self, other: &ReweightState) {
        self.theta_w.clone_from(&other.theta_w);
        let (count, mean, m2, scale) = self.features.sums_mut();
        let (other_count, other_mean, other_m2, other_scale) = other.features.sums();
        *count = other_count;
        for (to, from) in [(mean, other_mean), (m2, other_m2), (scale, other_scale)] {
            to.clear();
            to.extend_from_slice(from);
        }
        self.meta_steps = other.meta_steps;
        self.version = other.version;
    }
}

/// The weight network, its state and the meta step's buffers.
#[derive(Debug, Clone)]
pub struct Reweighter {
    /// The network.
    pub net: WeightNet,
    /// Parameters, optimiser, statistics.
    pub state: ReweightState,
    inner_lr: f32,
    optimizer: WeightOptimizer,
    /// `μ_w`.
    lr: f32,
    grid: SetGrid,
    x: Vec<f32>,
    cache: WeightCache<f32>,
    chain: ChainWorkspace<f32>,
    g: Vec<f32>,
    noise: [Vec<f32>; 4],
    spread: SpreadScratch,
}

impl Reweighter {
    /// A fresh weight network for sets of `obs_dim`-wide states and `act_dim` actions;
    /// `θ_w` is drawn from `rng`.
    pub fn new(obs_dim: usize, act_dim: usize, config: &ReweightConfig, rng: &mut dyn Rng) -> Self {
        let dim = TransitionSets::feature_dim(obs_dim, act_dim);
        let net = WeightNet::new(dim, config.gru_hidden);
        let mut theta_w = vec![0.0; net.num_params()];
        net.init(&mut theta_w, config.last_bias, rng);
        let adam = Adam::new(AdamConfig { lr: config.lr, ..AdamConfig::default() }, theta_w.len());
        let state = ReweightState {
            theta_w,
            adam,
            features: RunningStandardizer::new(dim),
            meta_steps: 0,
            version: 0,
        };
        Self::from_state(net, state, config)
    }

    /// A weight learner around a restored `state`.
    ///
    /// # Errors
    /// If `state` does not fit the network `config` and the widths describe.
    pub fn restore(
        obs_dim: usize,
        act_dim: usize,
        config: &ReweightConfig,
        state: ReweightState,
    ) -> Result<Self, String> {
        let dim = TransitionSets::feature_dim(obs_dim, act_dim);
        let net = WeightNet::new(dim, config.gru_hidden);
        if state.theta_w.len() != net.num_params() || state.features.dim() != dim {
            return Err(format!(
                "the checkpoint's weight network has {} parameters over {} features, but \
                 [reweight] gru_hidden = {} needs {} over {dim}",
                state.theta_w.len(),
                state.features.dim(),
                config.gru_hidden,
                net.num_params()
            ));
        }
        Ok(Self::from_state(net, state, config))
    }

    fn from_state(net: WeightNet, state: ReweightState, config: &ReweightConfig) -> Self {
        Self {
            net,
            state,
            inner_lr: config.inner_lr as f32,
            optimizer: config.optimizer,
            lr: config.lr as f32,
            grid: SetGrid::default(),
            x: Vec::new(),
            cache: WeightCache::default(),
            chain: ChainWorkspace::default(),
            g: Vec::new(),
            noise: Default::default(),
            spread: SpreadScratch::default(),
        }
    }

    /// `∂J_meta/∂θ_w` of the last meta step (empty before the first).
    pub fn gradient(&self) -> &[f32] {
        &self.g
    }

    /// Merges the features of `sets` into the running statistics.
    pub fn observe(&mut self, sets: &TransitionSets) {
        self.state.features.update(&sets.features);
        self.state.version += 1;
    }

    /// Places the sets on the grid and standardises their feature rows.
    fn prepare(
        &mut self,
        features: &[f32],
        rollout: &[u32],
        depth: &[u32],
    ) -> Result<(), SetGridError> {
        self.grid.place(rollout, depth)?;
        let dim = self.net.feature_dim();
        if features.len() != dim * rollout.len() {
            return Err(SetGridError::Features { found: features.len(), sets: rollout.len(), dim });
        }
        self.x.resize(features.len(), 0.0);
        self.state.features.apply(features, &mut self.x);
        Ok(())
    }

    /// The weights of `sets` with the newest `θ_w` and statistics, into `weights`.
    ///
    /// # Errors
    /// If the sets' rollout ids and depths do not describe whole rollouts.
    pub fn score(
        &mut self,
        sets: &TransitionSets,
        weights: &mut Vec<f32>,
    ) -> Result<(), SetGridError> {
        SetScorer::score(self, &sets.features, &sets.rollout, &sets.depth, weights)
    }

    /// One meta step (Algorithm 1, "training the weight function"): `sets` are imaginary
    /// sets from real start states along real action sequences, `real` the `N_v` real
    /// transitions of `J_meta`; the features of `sets` join the statistics first. Noise is
    /// drawn from `rng`.
    ///
    /// # Errors
    /// If the sets' rollout ids and depths do not describe whole rollouts.
    pub fn meta_step(
        &mut self,
        sac: &Sac<f32>,
        sets: &TransitionSets,
        real: &Batch,
        rng: &mut dyn Rng,
    ) -> Result<MetaStats, SetGridError> {
        self.observe(sets);
        self.prepare(&sets.features, &sets.rollout, &sets.depth)?;
        let (n, s, act) = (sets.len(), sets.samples, sets.act_dim);
        for (buf, len) in self.noise.iter_mut().zip([n * s, n, real.n, real.n]) {
            buf.resize(act * len, 0.0);
            normal_noise(rng, buf);
        }
        let meta_sets = MetaSets {
            n,
            samples: s,
            states: &sets.states,
            actions: &sets.actions,
            rewards: &sets.rewards,
            next_states: &sets.next_states,
            terminals: &sets.terminals,
        };
        let [imagined_next, imagined, real_next, real_noise] = &self.noise;
        let noise = MetaNoise { imagined_next, imagined, real_next, real: real_noise };
        let st = &sac.state;
        let params = MetaParams {
            q: &st.q,
            q_target: &st.q_target,
            policy: &st.policy,
            alpha: sac.alpha(),
            gamma: sac.gamma(),
            inner_lr: self.inner_lr,
        };
        self.g.resize(self.state.theta_w.len(), 0.0);
        let objective = weight_net_gradient(
            &self.net,
            &self.state.theta_w,
            &self.x,
            &self.grid,
            &sac.nets,
            &params,
            &meta_sets,
            &SacBatch::from(real),
            &noise,
            &mut self.chain,
            &mut self.g,
        );
        // Algorithm 1: θ_w ← θ_w − μ_w ∇_{θ_w} J_meta (or Adam's rescaled step).
        match self.optimizer {
            WeightOptimizer::Adam => self.state.adam.step(&mut self.state.theta_w, &self.g),
            WeightOptimizer::Sgd => {
                for (theta, &g) in self.state.theta_w.iter_mut().zip(&self.g) {
                    *theta -= self.lr * g;
                }
            }
        }
        self.state.meta_steps += 1;
        self.state.version += 1;
        let mut stats = MetaStats {
            objective: objective.total.f64(),
            critic: objective.critic.f64(),
            actor: objective.actor.f64(),
            sets: n,
            grad_norm: self.g.iter().map(|&g| f64::from(g).powi(2)).sum::<f64>().sqrt(),
            critic_step_rms: objective.critic_step_rms.f64(),
            actor_step_rms: objective.actor_step_rms.f64(),
            ..MetaStats::default()
        };
        let features = &self.state.features;
        let weights = &self.chain.weights;
        weight_and_feature_spread(&mut stats, weights, &sets.features, features, &mut self.spread);
        Ok(stats)
    }
}

impl SetScorer for Reweighter {
    type Error = SetGridError;

    fn version(&self) -> u64 {
        self.state.version
    }

    fn score(
        &mut self,
        features: &[f32],
        rollout: &[u32],
        depth: &[u32],
        weights: &mut Vec<f32>,
    ) -> Result<(), SetGridError> {
        self.prepare(features, rollout, depth)?;
        weights.resize(rollout.len(), 0.0);
        self.net.forward(&self.state.theta_w, &self.x, &self.grid, &mut self.cache, weights);
        Ok(())
    }
}
