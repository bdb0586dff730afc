//! The meta-gradient of the set weights (docs/design.md §3, the paper's Eq. 1–5), as a function of
//! explicit parameters so that finite differences can check it in f64.
//!
//! With `N` imaginary sets of `S = M·B` transitions each and weights `w_i`:
//! - Eq. 1: `θ_q' = θ_q − μ ∇ (1/N) Σ_i w_i J_Q(tr_i; θ_q)` and
//!   `θ_π' = θ_π − μ ∇ (1/N) Σ_i w_i J_π(tr_i; θ_π)`, where `J(tr_i)` sums over the set's `S`
//!   transitions (Eq. 2–3);
//! - Eq. 4: `J_meta = J_Q(real; θ_q') + J_π(real; θ_π')` over `N_v` real transitions (means);
//! - Eq. 5: `θ'` is linear in `w`, so
//!   `∂J_meta/∂w_i = −(μ/N) [∇J_Q(tr_i; θ_q)·∇J_Q(real; θ_q') + ∇J_π(tr_i; θ_π)·∇J_π(real; θ_π')]`.
//!
//! A set's `S` transitions share `(ŝ, a)`, so `∇J_Q(tr_i) = Σ_k (Q(ŝ, a) − y_k) ∇Q(ŝ, a) =
//! S (Q − ȳ_i) ∇Q`: the critics run on the `N` sets against the mean target `ȳ_i`, and only
//! the targets read all `N·S` next states. Likewise the actor loss of a set is `S` times the
//! loss of one reparameterised action at `ŝ_i`.
//!
//! The per-set dot products come from the imaginary passes' own backward deltas
//! ([`Mlp::sample_dots`](crate::nn::Mlp::sample_dots)): no per-set gradient is formed. Those
//! deltas carry each set's weight, so the product they give without a division is
//! `w_i ∂J_meta/∂w_i = ∂J_meta/∂ log w_i` — exactly what the weight network's sigmoid needs
//! (`∂J/∂z_i = (1 − w_i) ∂J/∂ log w_i`), and exact even where a weight underflows.
//!
//! Fixed within one meta step, so that `J_meta(w)` is a deterministic function: the critic
//! targets (computed at `θ` with the given noise), the reparameterisation noise of every
//! action, `α`, and the critics inside both actor losses (`θ_q`, not `θ_q'`: Eq. 5 pairs
//! `J_π` with `θ_π` alone).

use crate::algo::sac::{SacBatch, SacNets, SacWorkspace};
use crate::nn::Scalar;

/// The SAC parameters a meta step differentiates through (not modified).
#[derive(Debug, Clone, Copy)]
pub struct MetaParams<'a, T> {
    /// Twin critics `θ_q`.
    pub q: &'a [T],
    /// Target critics `θ̄_q` (they only enter the fixed targets).
    pub q_target: &'a [T],
    /// Policy `θ_π`.
    pub policy: &'a [T],
    /// Temperature `α`.
    pub alpha: T,
    /// Discount `γ`.
    pub gamma: T,
    /// Inner learning rate `μ` of Eq. 1.
    pub inner_lr: T,
}

/// The imaginary sets of one meta step, laid out as
/// [`TransitionSets`](crate::algo::imagine::TransitionSets): set `i` is `(ŝ_i, a_i)` with the
/// `S` samples `(r̂_ik, ŝ'_ik, d_ik)`, `k = 0..S`.
#[derive(Debug, Clone, Copy)]
pub struct MetaSets<'a, T> {
    /// Number of sets `N`.
    pub n: usize,
    /// Samples per set, `S = M·B`.
    pub samples: usize,
    /// `ŝ` of every set (`obs × N`).
    pub states: &'a [T],
    /// `a` of every set, in `[−1, 1]` (`A × N`).
    pub actions: &'a [T],
    /// `r̂` (`S × N`).
    pub rewards: &'a [T],
    /// `ŝ'` (`obs × S × N`).
    pub next_states: &'a [T],
    /// `d` as 1 / 0 (`S × N`).
    pub terminals: &'a [T],
}

/// The reparameterisation noise of one meta step (each `A ×` its batch).
#[derive(Debug, Clone, Copy)]
pub struct MetaNoise<'a, T> {
    /// `a'` of the imaginary critic targets, one per sample (`A × N·S`).
    pub imagined_next: &'a [T],
    /// `â` of the imaginary actor loss, one per set (`A × N`).
    pub imagined: &'a [T],
    /// `a'` of the real critic targets (`A × N_v`).
    pub real_next: &'a [T],
    /// `â` of the real actor loss (`A × N_v`).
    pub real: &'a [T],
}

/// `J_meta` and its two terms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MetaObjective<T> {
    /// `J_Q(real; θ_q') + J_π(real; θ_π')`.
    pub total: T,
    /// `J_Q(real; θ_q')`.
    pub critic: T,
    /// `J_π(real; θ_π')`.
    pub actor: T,
    /// Root mean square of the inner step `θ_q' − θ_q` per parameter.
    pub critic_step_rms: T,
    /// Root mean square of the inner step `θ_π' − θ_π` per parameter.
    pub actor_step_rms: T,
}

/// Buffers of [`meta_gradient`], sized on first use and reused.
#[derive(Debug, Clone, Default)]
pub struct MetaWorkspace<T> {
    imagined_critic: SacWorkspace<T>,
    imagined_actor: SacWorkspace<T>,
    real: SacWorkspace<T>,
    y_imagined: Vec<T>,
    y_mean: Vec<T>,
    y_real: Vec<T>,
    set_weights: Vec<T>,
    grad_q: Vec<T>,
    grad_policy: Vec<T>,
    q_inner: Vec<T>,
    policy_inner: Vec<T>,
    v_q: Vec<T>,
    v_policy: Vec<T>,
    critic_dots: Vec<T>,
    actor_dots: Vec<T>,
    scratch: Vec<T>,
}

/// `sqrt(mean(x²))`.
fn rms<T: Scalar>(x: &[T]) -> T {
    let n = T::of(x.len().max(1) as f64);
    (x.iter().fold(T::zero(), |a, &v| a + v * v) / n).sqrt()
}

/// `θ − μ g` into `out`.
fn inner_step<T: Scalar>(theta: &[T], g: &[T], mu: T, out: &mut Vec<T>) {
    out.clear();
    out.extend(theta.iter().zip(g).map(|(&t, &g)| t - mu * g));
}

/// `J_meta(θ'(w))` of Eq. 4 for the set weights `w` (`N`), and
/// `log_weight_grad[i] = w_i ∂J_meta/∂w_i` by Eq. 5 (see the [module docs](self)).
///
/// # Panics
/// If the slices do not have the lengths the docs of their fields give.
#[allow(clippy::too_many_arguments)]
pub fn meta_gradient<T: Scalar>(
    nets: &SacNets,
    params: &MetaParams<'_, T>,
    sets: &MetaSets<'_, T>,
    real: &SacBatch<'_, T>,
    noise: &MetaNoise<'_, T>,
    weights: &[T],
    ws: &mut MetaWorkspace<T>,
    log_weight_grad: &mut [T],
) -> MetaObjective<T> {
    let (s, n_sets) = (sets.samples, weights.len());
    assert_eq!(sets.n, n_sets, "meta step: {} sets but {n_sets} weights", sets.n);
    let p = *params;
    let mu = p.inner_lr;
    // Targets at θ with the fixed noise: constants of J_meta(w). They read only r, s', d.
    let samples = SacBatch {
        n: n_sets * s,
        obs: &[],
        actions: &[],
        rewards: sets.rewards,
        next_obs: sets.next_states,
        terminated: sets.terminals,
    };
    nets.critic_targets(
        p.policy,
        p.q_target,
        p.alpha,
        p.gamma,
        &samples,
        noise.imagined_next,
        &mut ws.imagined_critic,
        &mut ws.y_imagined,
    );
    nets.critic_targets(
        p.policy,
        p.q_target,
        p.alpha,
        p.gamma,
        real,
        noise.real_next,
        &mut ws.real,
        &mut ws.y_real,
    );
    let scale = T::of(s as f64);
    ws.y_mean.clear();
    ws.y_mean.extend(
        ws.y_imagined.chunks_exact(s).map(|y| y.iter().fold(T::zero(), |a, &b| a + b) / scale),
    );

    // Eq. 1 for θ_q: critic_loss's (1/N) Σ_i c_i ½ (Q_i − ȳ_i)² with c_i = S·w_i has the
    // gradient of (1/N) Σ_i w_i J_Q(tr_i).
    let set_batch = SacBatch {
        n: n_sets,
        obs: sets.states,
        actions: sets.actions,
        rewards: &[],
        next_obs: &[],
        terminated: &[],
    };
    ws.set_weights.clear();
    ws.set_weights.extend(weights.iter().map(|&w| w * scale));
    ws.grad_q.resize(p.q.len(), T::zero());
    nets.critic_loss(
        p.q,
        &set_batch,
        &ws.y_mean,
        Some(&ws.set_weights),
        &mut ws.imagined_critic,
        &mut ws.grad_q,
    );
    inner_step(p.q, &ws.grad_q, mu, &mut ws.q_inner);

    // Eq. 1 for θ_π, with the same c_i.
    ws.grad_policy.resize(p.policy.len(), T::zero());
    nets.actor_loss(
        p.policy,
        p.q,
        p.alpha,
        sets.states,
        n_sets,
        noise.imagined,
        Some(&ws.set_weights),
        &mut ws.imagined_actor,
        &mut ws.grad_policy,
    );
    inner_step(p.policy, &ws.grad_policy, mu, &mut ws.policy_inner);

    // Eq. 4 at θ', and its gradients v = ∇J(real; θ').
    ws.v_q.resize(p.q.len(), T::zero());
    let critic = nets.critic_loss(&ws.q_inner, real, &ws.y_real, None, &mut ws.real, &mut ws.v_q);
    ws.v_policy.resize(p.policy.len(), T::zero());
    let actor = nets.actor_loss(
        &ws.policy_inner,
        p.q,
        p.alpha,
        real.obs,
        real.n,
        noise.real,
        None,
        &mut ws.real,
        &mut ws.v_policy,
    );

    // Eq. 5: both imaginary passes' deltas are (S·w_i/N)·(the set's delta), so the dots they
    // give, times −μ, are w_i ∂J_meta/∂w_i.
    ws.critic_dots.clear();
    ws.critic_dots.resize(n_sets, T::zero());
    let per = nets.critic.num_params();
    for twin in 0..2 {
        nets.critic.sample_dots(
            &ws.v_q[twin * per..(twin + 1) * per],
            ws.imagined_critic.critic_cache(twin),
            &mut ws.scratch,
            &mut ws.critic_dots,
        );
    }
    ws.actor_dots.clear();
    ws.actor_dots.resize(n_sets, T::zero());
    nets.policy.sample_dots(
        &ws.v_policy,
        ws.imagined_actor.policy_cache(),
        &mut ws.scratch,
        &mut ws.actor_dots,
    );
    for ((out, &c), &a) in
        log_weight_grad[..n_sets].iter_mut().zip(&ws.critic_dots).zip(&ws.actor_dots)
    {
        *out = -mu * (c + a);
    }
    MetaObjective {
        total: critic.loss + actor.loss,
        critic: critic.loss,
        actor: actor.loss,
        critic_step_rms: mu * rms(&ws.grad_q),
        actor_step_rms: mu * rms(&ws.grad_policy),
    }
}
