//! The meta-gradient of docs/design.md §3 (paper Eq. 1–5) against central finite differences in
//! f64: `∂J_meta/∂w_i` by per-set dot products against differences of `J_meta(θ'(w))`, and
//! `∂J_meta/∂θ_w` through the weight network against differences of the whole chain
//! (weight network → weights → θ' → J_meta).

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::algo::reweight::{
    ChainWorkspace, MetaNoise, MetaParams, MetaSets, MetaWorkspace, SetGrid, WeightNet,
    meta_gradient, weight_net_gradient,
};
use rewsac_common::algo::sac::{SacBatch, SacNets};
use rewsac_common::nn::Init;
use rewsac_common::nn::gradcheck::{assert_gradient, numerical_gradient, relative_error};

const OBS: usize = 3;
const ACT: usize = 2;
/// Transitions per set (`M·B`).
const S: usize = 4;
/// Sets: two rollouts of depth 3 and 2.
const N: usize = 5;
/// Real transitions of `J_meta`.
const NV: usize = 7;
/// Large enough that `J_meta` is visibly nonlinear in `w`.
const MU: f64 = 0.05;

fn uniform(rng: &mut StdRng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(lo..hi)).collect()
}

/// Small SAC networks with random parameters, random imaginary sets and real data, and
/// fixed noise.
struct Case {
    nets: SacNets,
    q: Vec<f64>,
    q_target: Vec<f64>,
    policy: Vec<f64>,
    set_states: Vec<f64>,
    set_actions: Vec<f64>,
    rewards: Vec<f64>,
    next_obs: Vec<f64>,
    terminated: Vec<f64>,
    real: [Vec<f64>; 5],
    noise: [Vec<f64>; 4],
}

impl Case {
    fn new(seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let nets = SacNets::new(OBS, ACT, &[6, 5]);
        let per = nets.critic.num_params();
        let mut q = vec![0.0; 2 * per];
        for twin in q.chunks_mut(per) {
            nets.critic.init(twin, Init::TorchDefault, None, &mut rng);
        }
        let q_target: Vec<f64> = q.iter().map(|v| v + rng.random_range(-0.05..0.05)).collect();
        let mut policy = vec![0.0; nets.policy.num_params()];
        nets.policy.init(&mut policy, Init::TorchDefault, None, &mut rng);
        let set_states = uniform(&mut rng, OBS * N, -1.0, 1.0);
        let set_actions = uniform(&mut rng, ACT * N, -0.9, 0.9);
        let mut terminated = vec![0.0; N * S];
        terminated[6] = 1.0;
        let mut real_done = vec![0.0; NV];
        real_done[3] = 1.0;
        Self {
            nets,
            q,
            q_target,
            policy,
            set_states,
            set_actions,
            rewards: uniform(&mut rng, N * S, -1.0, 1.0),
            next_obs: uniform(&mut rng, OBS * N * S, -1.0, 1.0),
            terminated,
            real: [
                uniform(&mut rng, OBS * NV, -1.0, 1.0),
                uniform(&mut rng, ACT * NV, -0.9, 0.9),
                uniform(&mut rng, NV, -1.0, 1.0),
                uniform(&mut rng, OBS * NV, -1.0, 1.0),
                real_done,
            ],
            noise: [
                uniform(&mut rng, ACT * N * S, -1.5, 1.5),
                uniform(&mut rng, ACT * N, -1.5, 1.5),
                uniform(&mut rng, ACT * NV, -1.5, 1.5),
                uniform(&mut rng, ACT * NV, -1.5, 1.5),
            ],
        }
    }

    fn params(&self) -> MetaParams<'_, f64> {
        MetaParams {
            q: &self.q,
            q_target: &self.q_target,
            policy: &self.policy,
            alpha: 0.3,
            gamma: 0.9,
            inner_lr: MU,
        }
    }

    fn sets(&self) -> MetaSets<'_, f64> {
        MetaSets {
            n: N,
            samples: S,
            states: &self.set_states,
            actions: &self.set_actions,
            rewards: &self.rewards,
            next_states: &self.next_obs,
            terminals: &self.terminated,
        }
    }

    fn real(&self) -> SacBatch<'_, f64> {
        let [obs, actions, rewards, next_obs, terminated] = &self.real;
        SacBatch { n: NV, obs, actions, rewards, next_obs, terminated }
    }

    fn noise(&self) -> MetaNoise<'_, f64> {
        let [imagined_next, imagined, real_next, real] = &self.noise;
        MetaNoise { imagined_next, imagined, real_next, real }
    }

    /// `J_meta(θ'(w))` and `w_i ∂J_meta/∂w_i`.
    fn meta(&self, w: &[f64]) -> (f64, Vec<f64>) {
        let mut grad = vec![0.0; N];
        let objective = meta_gradient(
            &self.nets,
            &self.params(),
            &self.sets(),
            &self.real(),
            &self.noise(),
            w,
            &mut MetaWorkspace::default(),
            &mut grad,
        );
        (objective.total, grad)
    }
}

/// `∂J_meta/∂w_i` from the per-set dot products equals central differences of `J_meta(θ'(w))`
/// (and so does its log-weight form), for several random cases.
#[test]
fn weight_gradient_matches_finite_differences() {
    for seed in 0..4 {
        let case = Case::new(seed);
        let mut rng = StdRng::seed_from_u64(100 + seed);
        let w = uniform(&mut rng, N, 0.2, 0.97);
        let (_, log_grad) = case.meta(&w);
        let grad: Vec<f64> = log_grad.iter().zip(&w).map(|(g, w)| g / w).collect();
        let err = assert_gradient("∂J_meta/∂w", &mut |w| case.meta(w).0, &w, &grad, 1e-6);
        let log_w: Vec<f64> = w.iter().map(|w| w.ln()).collect();
        let mut of_log = |u: &[f64]| case.meta(&u.iter().map(|u| u.exp()).collect::<Vec<_>>()).0;
        let numeric = numerical_gradient(&mut of_log, &log_w, 1e-6);
        let log_err = relative_error(&log_grad, &numeric);
        assert!(log_err <= 1e-6, "seed {seed}: ∂J_meta/∂log w relative error {log_err:e}");
        println!("seed {seed}: relative errors {err:.2e} (w), {log_err:.2e} (log w)");
    }
}

/// `J_meta` depends on the weights at all, through both terms: the check above would pass
/// trivially if it did not.
#[test]
fn both_terms_of_the_meta_objective_move_with_the_weights() {
    let case = Case::new(9);
    let (low, high) = (vec![0.1; N], vec![0.9; N]);
    let mut grad = vec![0.0; N];
    let [at_low, at_high] = [&low, &high].map(|w| {
        meta_gradient(
            &case.nets,
            &case.params(),
            &case.sets(),
            &case.real(),
            &case.noise(),
            w,
            &mut MetaWorkspace::default(),
            &mut grad,
        )
    });
    assert_ne!(at_low.critic, at_high.critic);
    assert_ne!(at_low.actor, at_high.actor);
    assert_eq!(at_low.total, at_low.critic + at_low.actor);
}

/// `∂J_meta/∂θ_w` through the weight network equals central differences of the whole chain.
#[test]
fn weight_network_chain_matches_finite_differences() {
    let case = Case::new(5);
    let mut rng = StdRng::seed_from_u64(6);
    let dim = 4;
    let net = WeightNet::new(dim, 3);
    let mut theta_w = vec![0.0f64; net.num_params()];
    net.init(&mut theta_w, 0.5, &mut rng);
    let x = uniform(&mut rng, dim * N, -1.5, 1.5);
    let mut grid = SetGrid::default();
    let placed = grid.place(&[0, 1, 0, 1, 0], &[0, 0, 1, 1, 2]);
    assert!(placed.is_ok(), "{placed:?}");
    let chain = |theta: &[f64], g: &mut [f64]| {
        let mut ws = ChainWorkspace::default();
        let objective = weight_net_gradient(
            &net,
            theta,
            &x,
            &grid,
            &case.nets,
            &case.params(),
            &case.sets(),
            &case.real(),
            &case.noise(),
            &mut ws,
            g,
        );
        (objective.total, ws.weights)
    };
    let mut g = vec![0.0; net.num_params()];
    let (_, weights) = chain(&theta_w, &mut g);
    assert!(weights.iter().all(|&w| w > 0.0 && w < 1.0), "{weights:?}");
    let mut scratch = vec![0.0; net.num_params()];
    let err = assert_gradient(
        "∂J_meta/∂θ_w",
        &mut |theta| chain(theta, &mut scratch).0,
        &theta_w,
        &g,
        1e-6,
    );
    println!("chain relative error {err:.2e}");
}

/// `J_meta` is Eq. 1–4 as written: θ' from the weighted losses of all `N·S` transitions (each
/// transition its own row, `J(tr_i)` a sum over the set), then SAC's losses on the real batch
/// at θ'. The meta step's set-level shortcut (`∇J_Q(tr_i) = S (Q − ȳ_i) ∇Q`) must agree.
#[test]
fn the_objective_is_eq_3_to_5_computed_transition_by_transition() {
    use rewsac_common::algo::sac::SacWorkspace;
    let case = Case::new(3);
    let w = uniform(&mut StdRng::seed_from_u64(4), N, 0.2, 0.97);
    let (from_meta, _) = case.meta(&w);

    let (nets, p) = (&case.nets, case.params());
    let (mut ws, mut y) = (SacWorkspace::new(false), Vec::new());
    let (mut obs, mut actions, mut c) = (Vec::new(), Vec::new(), Vec::new());
    let rows = case.set_states.chunks(OBS).zip(case.set_actions.chunks(ACT));
    for ((state, action), &w_i) in rows.zip(&w) {
        for _ in 0..S {
            obs.extend_from_slice(state);
            actions.extend_from_slice(action);
            // (1/(N·S)) Σ_r c_r ℓ_r = (1/N) Σ_i w_i Σ_k ℓ_ik.
            c.push(w_i * S as f64);
        }
    }
    let transitions = SacBatch {
        n: N * S,
        obs: &obs,
        actions: &actions,
        rewards: &case.rewards,
        next_obs: &case.next_obs,
        terminated: &case.terminated,
    };
    let [eps_next, eps, real_next, real_eps] = &case.noise;
    nets.critic_targets(
        p.policy,
        p.q_target,
        p.alpha,
        p.gamma,
        &transitions,
        eps_next,
        &mut ws,
        &mut y,
    );
    let mut g_q = vec![0.0; p.q.len()];
    nets.critic_loss(p.q, &transitions, &y, Some(&c), &mut ws, &mut g_q);
    let q_inner: Vec<f64> = p.q.iter().zip(&g_q).map(|(t, g)| t - MU * g).collect();
    let set_weights: Vec<f64> = w.iter().map(|w| w * S as f64).collect();
    let mut g_pi = vec![0.0; p.policy.len()];
    nets.actor_loss(
        p.policy,
        p.q,
        p.alpha,
        &case.set_states,
        N,
        eps,
        Some(&set_weights),
        &mut ws,
        &mut g_pi,
    );
    let pi_inner: Vec<f64> = p.policy.iter().zip(&g_pi).map(|(t, g)| t - MU * g).collect();

    let real = case.real();
    let mut y_real = Vec::new();
    nets.critic_targets(
        p.policy,
        p.q_target,
        p.alpha,
        p.gamma,
        &real,
        real_next,
        &mut ws,
        &mut y_real,
    );
    let mut scratch = vec![0.0; p.q.len().max(p.policy.len())];
    let jq = nets.critic_loss(&q_inner, &real, &y_real, None, &mut ws, &mut scratch[..p.q.len()]);
    let jpi = nets.actor_loss(
        &pi_inner,
        p.q,
        p.alpha,
        real.obs,
        NV,
        real_eps,
        None,
        &mut ws,
        &mut scratch[..p.policy.len()],
    );
    let direct = jq.loss + jpi.loss;
    assert!(
        (from_meta - direct).abs() <= 1e-12 * direct.abs(),
        "meta step {from_meta}, Eq. 1–4 directly {direct}"
    );
}
