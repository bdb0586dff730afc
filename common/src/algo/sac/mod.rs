//! Soft actor–critic (Haarnoja et al. 2018) with twin critics, target critics, a tanh-Gaussian
//! policy and automatic temperature: [`losses`] holds the math as functions of parameters,
//! [`Sac`] the learner's state and its update.
//!
//! One [`Sac::update`] follows Stable-Baselines3's order: the temperature used by the targets
//! and the actor loss is `α` before this update's temperature step; the critics step first
//! (each target critic following its critic by Polyak averaging right away — nothing after
//! reads the targets), then the actor differentiates through the updated critics.

pub mod losses;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

pub use losses::{ActorPass, CriticPass, SacBatch, SacNets, SacWorkspace};

use crate::config::SacConfig;
use crate::nn::{Adam, AdamConfig, Init, Scalar, polyak, with_gemm_threads};

/// Everything of a SAC learner that a checkpoint must hold: parameters and optimiser moments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacState<T> {
    /// Twin critics `[θ_Q1 | θ_Q2]`.
    pub q: Vec<T>,
    /// Target critics `θ̄_Q`.
    pub q_target: Vec<T>,
    /// Policy `θ_π`.
    pub policy: Vec<T>,
    /// `log α`.
    pub log_alpha: T,
    /// Adam of each critic.
    pub adam_q: [Adam<T>; 2],
    /// Adam of the policy.
    pub adam_policy: Adam<T>,
    /// Adam of `log α`.
    pub adam_alpha: Adam<T>,
    /// Updates taken.
    pub updates: u64,
}

impl<T: Copy> SacState<T> {
    /// `θ_Q`, `θ̄_Q` and `log α` end to end into `out` (replacing its contents): what weight
    /// meta needs of the learner's critics, and what the critic checksum covers.
    pub fn critic_vector(&self, out: &mut Vec<T>) {
        out.clear();
        out.extend_from_slice(&self.q);
        out.extend_from_slice(&self.q_target);
        out.push(self.log_alpha);
    }
}

/// What one update measured.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SacStats {
    /// `J_Q`.
    pub critic_loss: f64,
    /// `J_π`.
    pub actor_loss: f64,
    /// `α` used by this update.
    pub alpha: f64,
    /// `−mean log π(â|s)`.
    pub entropy: f64,
    /// Mean `Q_1(s, a)`.
    pub q_mean: f64,
}

/// A SAC learner: networks, state, hyper-parameters and reusable buffers.
#[derive(Debug, Clone)]
pub struct Sac<T> {
    /// The networks.
    pub nets: SacNets,
    /// Parameters and optimisers.
    pub state: SacState<T>,
    gamma: T,
    tau: T,
    target_entropy: T,
    ws: SacWorkspace<T>,
    grad_q: Vec<T>,
    grad_policy: Vec<T>,
    eps: Vec<T>,
    eps_next: Vec<T>,
    targets: Vec<T>,
}

/// Fills `out` with standard normal draws.
pub fn normal_noise<T: Scalar>(rng: &mut dyn Rng, out: &mut [T]) {
    for x in out {
        let z: f64 = StandardNormal.sample(rng);
        *x = T::of(z);
    }
}

impl<T: Scalar> Sac<T> {
    /// A fresh learner for `obs_dim`-wide observations and `act_dim` actions; initial
    /// parameters are drawn from `rng` (PyTorch's default initialisation, as the references).
    pub fn new(obs_dim: usize, act_dim: usize, config: &SacConfig, rng: &mut dyn Rng) -> Self {
        Self::init(obs_dim, act_dim, config, rng)
    }

    /// The learner's networks at the start of the run seeded with `seed`, from its
    /// [`INITIAL`](crate::rng::INITIAL) stream: every process that needs them before the
    /// learner's first snapshot (an actor's policy, weight-meta's copy) builds the same ones.
    pub fn initial(obs_dim: usize, act_dim: usize, config: &SacConfig, seed: u64) -> Self {
        let mut rng = crate::rng::stream(seed, crate::rng::Role::Learner, crate::rng::INITIAL);
        Self::init(obs_dim, act_dim, config, &mut rng)
    }

    fn init(obs_dim: usize, act_dim: usize, config: &SacConfig, rng: &mut dyn Rng) -> Self {
        let nets = SacNets::for_config(obs_dim, act_dim, config);
        let mut q = vec![T::zero(); nets.twin_len()];
        let per = nets.critic.num_params();
        for i in 0..2 {
            nets.critic.init(&mut q[i * per..(i + 1) * per], Init::TorchDefault, None, rng);
        }
        let mut policy = vec![T::zero(); nets.policy.num_params()];
        nets.policy.init(&mut policy, Init::TorchDefault, None, rng);
        let adam = AdamConfig { lr: config.lr, ..AdamConfig::default() };
        let state = SacState {
            q_target: q.clone(),
            adam_q: [Adam::new(adam, per), Adam::new(adam, per)],
            adam_policy: Adam::new(adam, policy.len()),
            adam_alpha: Adam::new(adam, 1),
            q,
            policy,
            log_alpha: T::of(config.init_alpha.ln()),
            updates: 0,
        };
        Self::from_state(nets, state, config)
    }

    /// A learner around a restored `state` (from a checkpoint).
    pub fn from_state(nets: SacNets, state: SacState<T>, config: &SacConfig) -> Self {
        Self {
            gamma: T::of(config.gamma),
            tau: T::of(config.tau),
            target_entropy: T::of(-config.target_entropy_scale * nets.act_dim as f64),
            grad_q: vec![T::zero(); state.q.len()],
            grad_policy: vec![T::zero(); state.policy.len()],
            nets,
            state,
            ws: SacWorkspace::new(config.threads > 1),
            eps: Vec::new(),
            eps_next: Vec::new(),
            targets: Vec::new(),
        }
    }

    /// `α = exp(log α)`.
    pub fn alpha(&self) -> T {
        self.state.log_alpha.exp()
    }

    /// The discount `γ`.
    pub fn gamma(&self) -> T {
        self.gamma
    }

    /// The target entropy `H̄`.
    pub fn target_entropy(&self) -> T {
        self.target_entropy
    }

    /// One gradient step of critics, policy and temperature on `batch`, each sample's losses
    /// scaled by `weights[r]` (`None`: all ones). Noise is drawn from `rng`.
    pub fn update(
        &mut self,
        batch: &SacBatch<'_, T>,
        weights: Option<&[T]>,
        rng: &mut dyn Rng,
    ) -> SacStats {
        let (n, a_dim) = (batch.n, self.nets.act_dim);
        self.eps.resize(a_dim * n, T::zero());
        self.eps_next.resize(a_dim * n, T::zero());
        normal_noise(rng, &mut self.eps_next);
        normal_noise(rng, &mut self.eps);
        self.step(batch, weights)
    }

    /// [`Sac::update`] with given noise: `eps_next` for the next actions of the critic
    /// targets and `eps` for the actor's actions (each `A × n`), as `update` draws them in
    /// that order. Parity tests inject a reference implementation's noise here.
    ///
    /// # Panics
    /// If a noise slice is not `A × n` long.
    pub fn update_with_noise(
        &mut self,
        batch: &SacBatch<'_, T>,
        weights: Option<&[T]>,
        eps_next: &[T],
        eps: &[T],
    ) -> SacStats {
        let len = self.nets.act_dim * batch.n;
        assert!(
            eps_next.len() == len && eps.len() == len,
            "SAC noise: {len} values each expected, got {} and {}",
            eps_next.len(),
            eps.len()
        );
        self.eps_next.clear();
        self.eps_next.extend_from_slice(eps_next);
        self.eps.clear();
        self.eps.extend_from_slice(eps);
        self.step(batch, weights)
    }

    /// The update on the noise already in `self.eps_next` and `self.eps`, on two threads if
    /// the workspace is parallel (the critics in `losses::both`, the other products split).
    fn step(&mut self, batch: &SacBatch<'_, T>, weights: Option<&[T]>) -> SacStats {
        let threads = if self.ws.parallel { 2 } else { 1 };
        with_gemm_threads(threads, || self.step_on_noise(batch, weights))
    }

    fn step_on_noise(&mut self, batch: &SacBatch<'_, T>, weights: Option<&[T]>) -> SacStats {
        let n = batch.n;
        let alpha = self.alpha();
        let s = &mut self.state;

        self.nets.critic_targets(
            &s.policy,
            &s.q_target,
            alpha,
            self.gamma,
            batch,
            &self.eps_next,
            &mut self.ws,
            &mut self.targets,
        );
        let critic = self.nets.critic_loss(
            &s.q,
            batch,
            &self.targets,
            weights,
            &mut self.ws,
            &mut self.grad_q,
        );
        // Each critic steps and its target follows (the actor below reads neither target).
        let (q1, q2) = s.q.split_at_mut(self.nets.critic.num_params());
        let (t1, t2) = s.q_target.split_at_mut(q1.len());
        let (g1, g2) = self.grad_q.split_at(q1.len());
        let [a1, a2] = s.adam_q.each_mut();
        let tau = self.tau;
        losses::both(self.ws.parallel, [(q1, t1, g1, a1), (q2, t2, g2, a2)], |_, (q, t, g, a)| {
            a.step(q, g);
            polyak(t, q, tau);
        });

        let actor = self.nets.actor_loss(
            &s.policy,
            &s.q,
            alpha,
            batch.obs,
            n,
            &self.eps,
            weights,
            &mut self.ws,
            &mut self.grad_policy,
        );
        s.adam_policy.step(&mut s.policy, &self.grad_policy);

        // α is trained on every sample without weights (docs/design.md §3).
        let g_alpha = SacNets::temperature_gradient(&self.ws.log_prob, self.target_entropy);
        let mut log_alpha = [s.log_alpha];
        s.adam_alpha.step(&mut log_alpha, &[g_alpha]);
        s.log_alpha = log_alpha[0];

        s.updates += 1;
        SacStats {
            critic_loss: critic.loss.f64(),
            actor_loss: actor.loss.f64(),
            alpha: alpha.f64(),
            entropy: actor.entropy.f64(),
            q_mean: critic.q_mean.f64(),
        }
    }

    /// The noise of the last draw: `(ε', ε)` of the last [`Sac::update`]; after [`Sac::act`]
    /// with a generator, `ε` is that action's noise instead. For traces (`train::trace`).
    pub fn last_noise(&self) -> (&[T], &[T]) {
        (&self.eps_next, &self.eps)
    }

    /// `min(Q₁, Q₂)(s, a)` of `n` observations and actions (`A × n`, in `[−1, 1]`) into `out`.
    pub fn q_min(&mut self, obs: &[T], actions: &[T], n: usize, out: &mut [T]) {
        self.nets.q_min(&self.state.q, obs, actions, n, &mut self.ws, out);
    }

    /// Actions in `[−1, 1]` for `n` observations: deterministic `tanh μ` if `rng` is `None`,
    /// else sampled at temperature factor `temperature` (1 for π, `λ_e` for π_e).
    pub fn act(
        &mut self,
        obs: &[T],
        n: usize,
        rng: Option<&mut dyn Rng>,
        temperature: T,
        actions: &mut [T],
    ) {
        let eps = match rng {
            None => None,
            Some(rng) => {
                self.eps.resize(self.nets.act_dim * n, T::zero());
                normal_noise(rng, &mut self.eps);
                Some(&self.eps[..])
            }
        };
        self.nets.act(&self.state.policy, obs, n, eps, temperature, &mut self.ws, actions);
    }
}
