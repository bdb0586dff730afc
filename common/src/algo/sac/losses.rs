//! SAC's networks and losses (docs/design.md §3), each a function of explicit parameter slices so
//! that gradients can be checked against finite differences and reused by the meta step.
//!
//! With per-sample weights `w` (all ones for plain SAC) and batch size `n`:
//! - critic target `y = r + γ(1 − d)(min_i Q̄_i(s', a') − α log π(a'|s'))`, `a' ~ π(·|s')`;
//! - `J_Q = (1/n) Σ_r w_r Σ_i ½ (Q_i(s_r, a_r) − y_r)²` (twin critics `i = 1, 2`);
//! - `J_π = (1/n) Σ_r w_r (α log π(â_r|s_r) − min_i Q_i(s_r, â_r))`, `â` reparameterised;
//! - `J(α) = −log α · mean(log π(â|s) + H̄)` with target entropy `H̄` (unweighted).
//!
//! `d` is the termination flag only: a truncated episode still bootstraps.

use crate::nn::{Activation, Mlp, MlpCache, PredictScratch, Scalar, TanhGaussian};

/// The networks of SAC: twin critics `Q(s, a)` (one layout, two parameter blocks) and the
/// tanh-Gaussian policy `π(a|s)`. Actions live in `[−1, 1]^A`.
#[derive(Debug, Clone, PartialEq)]
pub struct SacNets {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width `A`.
    pub act_dim: usize,
    /// One critic, `[s, a] → Q` (the twin vector holds two of its parameter blocks).
    pub critic: Mlp,
    /// `s → [μ, log σ]`.
    pub policy: Mlp,
    /// The policy's squashed Gaussian.
    pub head: TanhGaussian,
}

/// One minibatch; column-major, sample `r`'s observation at `obs[r·obs_dim..]`.
#[derive(Debug, Clone, Copy)]
pub struct SacBatch<'a, T> {
    /// Number of samples.
    pub n: usize,
    /// `s`, `obs_dim × n`.
    pub obs: &'a [T],
    /// `a` in `[−1, 1]`, `A × n`.
    pub actions: &'a [T],
    /// `r`, `n`.
    pub rewards: &'a [T],
    /// `s'`, `obs_dim × n`.
    pub next_obs: &'a [T],
    /// `d` (1 if `s'` is terminal), `n`.
    pub terminated: &'a [T],
}

impl<'a> From<&'a crate::replay::Batch> for SacBatch<'a, f32> {
    /// A replay (or imaginary-pool) minibatch as SAC reads it.
    fn from(b: &'a crate::replay::Batch) -> Self {
        Self {
            n: b.n,
            obs: &b.obs,
            actions: &b.actions,
            rewards: &b.rewards,
            next_obs: &b.next_obs,
            terminated: &b.terminated,
        }
    }
}

/// Buffers of the losses, sized on first use and reused (no allocation in steady state).
#[derive(Debug, Clone, Default)]
pub struct SacWorkspace<T> {
    /// Run the two critics of every pass on two threads (same arithmetic, same results).
    pub parallel: bool,
    critic_input: Vec<T>,
    lanes: [Lane<T>; 2],
    policy_cache: MlpCache<T>,
    predict: PredictScratch<T>,
    raw: Vec<T>,
    actions: Vec<T>,
    /// `log π(â_r|s_r)` of the last actor pass (`n`), for the temperature loss.
    pub log_prob: Vec<T>,
    d_actions: Vec<T>,
    d_log_prob: Vec<T>,
    d_raw: Vec<T>,
}

impl<T: Scalar> SacWorkspace<T> {
    /// Empty buffers; `parallel` runs the twin critics on two threads.
    pub fn new(parallel: bool) -> Self {
        Self { parallel, ..Self::default() }
    }

    /// Critic `i`'s forward cache of the last pass; after [`SacNets::critic_loss`] it holds
    /// the backward pass's deltas too, for per-sample dot products ([`Mlp::sample_dots`]).
    pub fn critic_cache(&self, i: usize) -> &MlpCache<T> {
        &self.lanes[i].cache
    }

    /// The policy's forward cache of the last [`SacNets::actor_loss`], with its deltas.
    pub fn policy_cache(&self) -> &MlpCache<T> {
        &self.policy_cache
    }
}

/// One critic's buffers: the twins never share a buffer, so they can run concurrently.
#[derive(Debug, Clone, Default)]
struct Lane<T> {
    cache: MlpCache<T>,
    predict: PredictScratch<T>,
    q: Vec<T>,
    d_q: Vec<T>,
    d_input: Vec<T>,
    /// The samples whose minimum this critic attains (actor loss).
    rows: Vec<usize>,
}

/// `[f(0, a0), f(1, a1)]`, the first on [`crate::par`]'s helper thread if `parallel` (it
/// persists, so its GEMM packing buffers stay allocated). The results come back in order, so
/// sums over them do not depend on threads.
pub(super) fn both<A: Send, R: Send>(
    parallel: bool,
    [a0, a1]: [A; 2],
    f: impl Fn(usize, A) -> R + Sync,
) -> [R; 2] {
    if parallel {
        let (r0, r1) = crate::par::join(|| f(0, a0), || f(1, a1));
        [r0, r1]
    } else {
        [f(0, a0), f(1, a1)]
    }
}

/// Scalars of one critic pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticPass<T> {
    /// `J_Q`.
    pub loss: T,
    /// Mean of `Q_1(s, a)` over the batch.
    pub q_mean: T,
}

/// Scalars of one actor pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorPass<T> {
    /// `J_π`.
    pub loss: T,
    /// `−mean log π(â|s)`: the policy's entropy estimate.
    pub entropy: T,
}

fn resize<T: Scalar>(v: &mut Vec<T>, len: usize) {
    v.resize(len, T::zero());
}

/// Empties `v` and gives it room for `capacity` values: for a buffer that holds a varying
/// share of the batch, so that a new largest share does not reallocate it.
fn clear_with_room<V>(v: &mut Vec<V>, capacity: usize) {
    v.clear();
    v.reserve(capacity);
}

/// Writes `[a_r; b_r]` for every sample into `out` (`(da + db) × n`).
fn stack_columns<T: Scalar>(a: &[T], da: usize, b: &[T], db: usize, n: usize, out: &mut Vec<T>) {
    resize(out, (da + db) * n);
    for r in 0..n {
        let col = &mut out[r * (da + db)..(r + 1) * (da + db)];
        col[..da].copy_from_slice(&a[r * da..(r + 1) * da]);
        col[da..].copy_from_slice(&b[r * db..(r + 1) * db]);
    }
}

fn weight<T: Scalar>(weights: Option<&[T]>, r: usize) -> T {
    weights.map_or(T::one(), |w| w[r])
}

impl SacNets {
    /// Critics and policy with ReLU hidden layers of widths `hidden`, the exact squashing
    /// correction (see [`SacNets::with_squash_epsilon`]).
    pub fn new(obs_dim: usize, act_dim: usize, hidden: &[usize]) -> Self {
        let dims = |input: usize, output: usize| -> Vec<usize> {
            std::iter::once(input).chain(hidden.iter().copied()).chain([output]).collect()
        };
        Self {
            obs_dim,
            act_dim,
            critic: Mlp::new(&dims(obs_dim + act_dim, 1), Activation::Relu, Activation::Identity),
            policy: Mlp::new(&dims(obs_dim, 2 * act_dim), Activation::Relu, Activation::Identity),
            head: TanhGaussian { act_dim, squash_epsilon: 0.0 },
        }
    }

    /// The networks `config` describes (widths and squashing correction): what a fresh learner
    /// and a restored one are built from.
    pub fn for_config(obs_dim: usize, act_dim: usize, config: &crate::config::SacConfig) -> Self {
        Self::new(obs_dim, act_dim, &config.hidden).with_squash_epsilon(config.squash_epsilon)
    }

    /// The same networks with the policy's squashing correction `log(1 − tanh² u + ε)`.
    pub fn with_squash_epsilon(mut self, epsilon: f64) -> Self {
        self.head.squash_epsilon = epsilon;
        self
    }

    /// Length of the twin-critic vector `[θ_Q1 | θ_Q2]`.
    pub fn twin_len(&self) -> usize {
        2 * self.critic.num_params()
    }

    fn twin<'p, T>(&self, q: &'p [T], i: usize) -> &'p [T] {
        let p = self.critic.num_params();
        &q[i * p..(i + 1) * p]
    }

    /// Samples `a ~ π(·|s)` for `n` observations with noise `eps` (`A × n`) at temperature
    /// factor `temperature`; actions into `ws.actions`, log-probabilities into `ws.log_prob`.
    /// Keeps the policy's forward cache for [`SacNets::actor_loss`].
    fn sample_cached<T: Scalar>(
        &self,
        policy: &[T],
        obs: &[T],
        n: usize,
        eps: &[T],
        ws: &mut SacWorkspace<T>,
    ) {
        let raw = self.policy.forward(policy, obs, n, &mut ws.policy_cache);
        resize(&mut ws.actions, self.act_dim * n);
        resize(&mut ws.log_prob, n);
        self.head.sample(raw, eps, n, T::one(), &mut ws.actions, &mut ws.log_prob);
    }

    /// Critic targets `y` (`n`) of docs/design.md §3, with `a' = tanh(μ(s') + σ(s') ε')`.
    #[allow(clippy::too_many_arguments)]
    pub fn critic_targets<T: Scalar>(
        &self,
        policy: &[T],
        q_target: &[T],
        alpha: T,
        gamma: T,
        batch: &SacBatch<'_, T>,
        eps_next: &[T],
        ws: &mut SacWorkspace<T>,
        y: &mut Vec<T>,
    ) {
        let n = batch.n;
        resize(&mut ws.raw, 2 * self.act_dim * n);
        self.policy.predict(policy, batch.next_obs, n, &mut ws.raw, &mut ws.predict);
        resize(&mut ws.actions, self.act_dim * n);
        resize(&mut ws.log_prob, n);
        self.head.sample(&ws.raw, eps_next, n, T::one(), &mut ws.actions, &mut ws.log_prob);
        stack_columns(
            batch.next_obs,
            self.obs_dim,
            &ws.actions,
            self.act_dim,
            n,
            &mut ws.critic_input,
        );
        self.predict_twins(q_target, n, ws);
        resize(y, n);
        let [q1, q2] = [&ws.lanes[0].q, &ws.lanes[1].q];
        for (r, y) in y.iter_mut().enumerate() {
            let soft_value = q1[r].min(q2[r]) - alpha * ws.log_prob[r];
            *y = batch.rewards[r] + gamma * (T::one() - batch.terminated[r]) * soft_value;
        }
    }

    /// `J_Q` at critic parameters `q` against fixed targets `y`; writes `∂J_Q/∂θ_Q` into
    /// `grad` (twin length). The critics' caches stay in `ws` (for per-sample dots).
    pub fn critic_loss<T: Scalar>(
        &self,
        q: &[T],
        batch: &SacBatch<'_, T>,
        y: &[T],
        weights: Option<&[T]>,
        ws: &mut SacWorkspace<T>,
        grad: &mut [T],
    ) -> CriticPass<T> {
        let n = batch.n;
        let inv_n = T::one() / T::of(n as f64);
        stack_columns(
            batch.obs,
            self.obs_dim,
            batch.actions,
            self.act_dim,
            n,
            &mut ws.critic_input,
        );
        let (g1, g2) = grad.split_at_mut(self.critic.num_params());
        let input = &ws.critic_input;
        let [l1, l2] = ws.lanes.each_mut();
        let sums = both(ws.parallel, [(l1, g1), (l2, g2)], |i, (lane, g)| {
            let q = self.twin(q, i);
            let out = self.critic.forward(q, input, n, &mut lane.cache);
            resize(&mut lane.d_q, n);
            let (mut loss, mut q_sum) = (T::zero(), T::zero());
            for r in 0..n {
                let (w, err) = (weight(weights, r), out[r] - y[r]);
                loss += w * T::of(0.5) * err * err;
                lane.d_q[r] = inv_n * w * err;
                q_sum += out[r];
            }
            self.critic.backward(q, &mut lane.cache, &lane.d_q, g, None);
            (loss, q_sum)
        });
        let (loss, q_sum) = (sums[0].0 + sums[1].0, sums[0].1);
        CriticPass { loss: loss * inv_n, q_mean: q_sum * inv_n }
    }

    /// `J_π` at policy parameters `policy` with fixed critics `q`, temperature `alpha` and
    /// noise `eps` (`A × n`); writes `∂J_π/∂θ_π` into `grad`. Leaves `log π(â|s)` in
    /// `ws.log_prob`.
    #[allow(clippy::too_many_arguments)]
    pub fn actor_loss<T: Scalar>(
        &self,
        policy: &[T],
        q: &[T],
        alpha: T,
        obs: &[T],
        n: usize,
        eps: &[T],
        weights: Option<&[T]>,
        ws: &mut SacWorkspace<T>,
        grad: &mut [T],
    ) -> ActorPass<T> {
        let (a_dim, in_dim) = (self.act_dim, self.obs_dim + self.act_dim);
        let inv_n = T::one() / T::of(n as f64);
        self.sample_cached(policy, obs, n, eps, ws);
        stack_columns(obs, self.obs_dim, &ws.actions, a_dim, n, &mut ws.critic_input);
        let input = &ws.critic_input;
        both(ws.parallel, ws.lanes.each_mut(), |i, lane| {
            resize(&mut lane.q, n);
            let out = self.critic.forward(self.twin(q, i), input, n, &mut lane.cache);
            lane.q.copy_from_slice(out);
        });
        // ∂ min(Q₁, Q₂)/∂â flows through whichever critic attains the minimum (ties: Q₁), so
        // each critic backpropagates only its own samples: one critic's backward pass in all,
        // not two with half their inputs zero.
        let (mut loss, mut log_prob_sum) = (T::zero(), T::zero());
        resize(&mut ws.d_log_prob, n);
        let [l1, l2] = ws.lanes.each_mut();
        clear_with_room(&mut l1.rows, n);
        clear_with_room(&mut l2.rows, n);
        for r in 0..n {
            let w = weight(weights, r);
            let first = l1.q[r] <= l2.q[r];
            let q_min = if first { l1.q[r] } else { l2.q[r] };
            loss += w * (alpha * ws.log_prob[r] - q_min);
            log_prob_sum += ws.log_prob[r];
            ws.d_log_prob[r] = inv_n * w * alpha;
            if first { &mut l1.rows } else { &mut l2.rows }.push(r);
        }
        both(ws.parallel, ws.lanes.each_mut(), |i, lane| {
            lane.cache.keep_columns(&lane.rows);
            clear_with_room(&mut lane.d_q, n);
            lane.d_q.extend(lane.rows.iter().map(|&r| -inv_n * weight(weights, r)));
            clear_with_room(&mut lane.d_input, in_dim * n);
            resize(&mut lane.d_input, in_dim * lane.rows.len());
            self.critic.backward_input(
                self.twin(q, i),
                &mut lane.cache,
                &lane.d_q,
                &mut lane.d_input,
            );
        });
        resize(&mut ws.d_actions, a_dim * n);
        for lane in &ws.lanes {
            for (&r, d_in) in lane.rows.iter().zip(lane.d_input.chunks_exact(in_dim)) {
                ws.d_actions[r * a_dim..(r + 1) * a_dim].copy_from_slice(&d_in[self.obs_dim..]);
            }
        }
        resize(&mut ws.d_raw, 2 * a_dim * n);
        let raw = ws.policy_cache.output();
        self.head.backward(raw, eps, n, T::one(), &ws.d_actions, &ws.d_log_prob, &mut ws.d_raw);
        self.policy.backward(policy, &mut ws.policy_cache, &ws.d_raw, grad, None);
        ActorPass { loss: loss * inv_n, entropy: -log_prob_sum * inv_n }
    }

    /// `∂J(α)/∂log α = −mean(log π + H̄)` over the log-probabilities of the last actor pass.
    pub fn temperature_gradient<T: Scalar>(log_prob: &[T], target_entropy: T) -> T {
        let n = T::of(log_prob.len() as f64);
        -log_prob.iter().fold(T::zero(), |s, &lp| s + lp + target_entropy) / n
    }

    /// Both critics (parameters `q`, twin length) on the `n` stacked inputs in
    /// `ws.critic_input`, without a backward cache: `Q_i` into lane `i`'s `q`.
    fn predict_twins<T: Scalar>(&self, q: &[T], n: usize, ws: &mut SacWorkspace<T>) {
        let input = &ws.critic_input;
        both(ws.parallel, ws.lanes.each_mut(), |i, lane| {
            resize(&mut lane.q, n);
            self.critic.predict(self.twin(q, i), input, n, &mut lane.q, &mut lane.predict);
        });
    }

    /// `min(Q₁, Q₂)(s, a)` of `n` observations (`obs × n`) and actions (`A × n`) at critic
    /// parameters `q` (twin length), into `out` (`n`).
    pub fn q_min<T: Scalar>(
        &self,
        q: &[T],
        obs: &[T],
        actions: &[T],
        n: usize,
        ws: &mut SacWorkspace<T>,
        out: &mut [T],
    ) {
        stack_columns(obs, self.obs_dim, actions, self.act_dim, n, &mut ws.critic_input);
        self.predict_twins(q, n, ws);
        let [q1, q2] = [&ws.lanes[0].q, &ws.lanes[1].q];
        for (r, out) in out[..n].iter_mut().enumerate() {
            *out = q1[r].min(q2[r]);
        }
    }

    /// Actions (`A × n`, in `[−1, 1]`) for `n` observations: `tanh μ(s)` if `eps` is `None`,
    /// else a sample with noise `eps` (`A × n`) at temperature factor `temperature`.
    #[allow(clippy::too_many_arguments)]
    pub fn act<T: Scalar>(
        &self,
        policy: &[T],
        obs: &[T],
        n: usize,
        eps: Option<&[T]>,
        temperature: T,
        ws: &mut SacWorkspace<T>,
        actions: &mut [T],
    ) {
        resize(&mut ws.raw, 2 * self.act_dim * n);
        self.policy.predict(policy, obs, n, &mut ws.raw, &mut ws.predict);
        match eps {
            None => self.head.mode(&ws.raw, n, actions),
            Some(eps) => {
                resize(&mut ws.log_prob, n);
                self.head.sample(&ws.raw, eps, n, temperature, actions, &mut ws.log_prob);
            }
        }
    }
}
