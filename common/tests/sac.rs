//! SAC's losses against finite differences (f64), its critic targets against the formula,
//! and the update's bookkeeping: target averaging, the temperature's direction, weights,
//! determinism.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::algo::sac::{Sac, SacBatch, SacNets, SacWorkspace, normal_noise};
use rewsac_common::config::SacConfig;
use rewsac_common::nn::gradcheck::assert_gradient;

const TOL: f64 = 1e-6;
const N: usize = 6;
const OBS: usize = 3;
const ACT: usize = 2;

fn config() -> SacConfig {
    SacConfig {
        hidden: vec![5, 4],
        lr: 1e-2,
        batch_size: N,
        gamma: 0.9,
        tau: 0.1,
        init_alpha: 0.5,
        target_entropy_scale: 1.0,
        random_steps: 0,
        updates_per_step: 1,
        squash_epsilon: 1e-6,
        threads: 1,
    }
}

fn uniform(rng: &mut StdRng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(lo..hi)).collect()
}

/// A random minibatch; sample 2 is terminal.
struct Data {
    obs: Vec<f64>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    next_obs: Vec<f64>,
    terminated: Vec<f64>,
}

impl Data {
    fn new(rng: &mut StdRng) -> Self {
        let mut terminated = vec![0.0; N];
        terminated[2] = 1.0;
        Self {
            obs: uniform(rng, OBS * N, -1.0, 1.0),
            actions: uniform(rng, ACT * N, -0.9, 0.9),
            rewards: uniform(rng, N, -1.0, 1.0),
            next_obs: uniform(rng, OBS * N, -1.0, 1.0),
            terminated,
        }
    }

    fn batch(&self) -> SacBatch<'_, f64> {
        SacBatch {
            n: N,
            obs: &self.obs,
            actions: &self.actions,
            rewards: &self.rewards,
            next_obs: &self.next_obs,
            terminated: &self.terminated,
        }
    }
}

/// `data = [obs, actions, rewards, next_obs, …]` as a batch of `n`.
fn batch_of<'a, T>(n: usize, data: &'a [Vec<T>], terminated: &'a [T]) -> SacBatch<'a, T> {
    SacBatch {
        n,
        obs: &data[0],
        actions: &data[1],
        rewards: &data[2],
        next_obs: &data[3],
        terminated,
    }
}

fn to32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

fn learner(seed: u64) -> Sac<f64> {
    Sac::new(OBS, ACT, &config(), &mut StdRng::seed_from_u64(seed))
}

#[test]
fn critic_loss_gradient_matches_finite_differences() {
    let mut rng = StdRng::seed_from_u64(1);
    let sac = learner(2);
    let data = Data::new(&mut rng);
    let y = uniform(&mut rng, N, -1.0, 1.0);
    let w = uniform(&mut rng, N, 0.2, 1.5);
    let mut ws = SacWorkspace::default();
    let mut g = vec![0.0; sac.nets.twin_len()];
    sac.nets.critic_loss(&sac.state.q, &data.batch(), &y, Some(&w), &mut ws, &mut g);
    let mut f = |q: &[f64]| {
        let mut scratch = vec![0.0; q.len()];
        let ws = &mut SacWorkspace::default();
        sac.nets.critic_loss(q, &data.batch(), &y, Some(&w), ws, &mut scratch).loss
    };
    assert_gradient("J_Q dθ_Q", &mut f, &sac.state.q, &g, TOL);
}

#[test]
fn actor_loss_gradient_matches_finite_differences() {
    let mut rng = StdRng::seed_from_u64(3);
    let sac = learner(4);
    let data = Data::new(&mut rng);
    let mut eps = vec![0.0; ACT * N];
    normal_noise(&mut rng, &mut eps);
    let w = uniform(&mut rng, N, 0.2, 1.5);
    let alpha = 0.3;
    let loss = |p: &[f64], g: &mut [f64]| {
        let ws = &mut SacWorkspace::default();
        let q = &sac.state.q;
        sac.nets.actor_loss(p, q, alpha, &data.obs, N, &eps, Some(&w), ws, g).loss
    };
    let mut g = vec![0.0; sac.state.policy.len()];
    loss(&sac.state.policy, &mut g);
    let mut f = |p: &[f64]| loss(p, &mut vec![0.0; p.len()]);
    assert_gradient("J_π dθ_π", &mut f, &sac.state.policy, &g, TOL);
}

#[test]
fn critic_targets_follow_the_formula_and_stop_at_termination() {
    let mut rng = StdRng::seed_from_u64(5);
    let sac = learner(6);
    let data = Data::new(&mut rng);
    let mut eps = vec![0.0; ACT * N];
    normal_noise(&mut rng, &mut eps);
    let (alpha, gamma) = (0.7, 0.9);
    let mut ws = SacWorkspace::default();
    let mut y = Vec::new();
    let (policy, q_target) = (&sac.state.policy, &sac.state.q_target);
    sac.nets.critic_targets(policy, q_target, alpha, gamma, &data.batch(), &eps, &mut ws, &mut y);
    // By hand, one sample at a time: a' and log π(a'|s') from the policy, then both targets.
    let nets = &sac.nets;
    for r in 0..N {
        let s_next = &data.next_obs[r * OBS..(r + 1) * OBS];
        let mut raw = vec![0.0; 2 * ACT];
        let mut cache = Default::default();
        raw.copy_from_slice(nets.policy.forward(policy, s_next, 1, &mut cache));
        let (mut a, mut lp) = (vec![0.0; ACT], vec![0.0; 1]);
        nets.head.sample(&raw, &eps[r * ACT..(r + 1) * ACT], 1, 1.0, &mut a, &mut lp);
        let input: Vec<f64> = s_next.iter().chain(&a).copied().collect();
        let per = nets.critic.num_params();
        let q = |i: usize| {
            let mut c = Default::default();
            nets.critic.forward(&q_target[i * per..(i + 1) * per], &input, 1, &mut c)[0]
        };
        let bootstrap = (1.0 - data.terminated[r]) * gamma * (q(0).min(q(1)) - alpha * lp[0]);
        let expected = data.rewards[r] + bootstrap;
        assert!((y[r] - expected).abs() < 1e-12, "sample {r}: {} vs {expected}", y[r]);
    }
    assert_eq!(y[2], data.rewards[2], "a terminal transition does not bootstrap");
}

#[test]
fn targets_average_toward_the_critics_by_tau() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut sac = learner(8);
    let data = Data::new(&mut rng);
    let before = sac.state.q_target.clone();
    sac.update(&data.batch(), None, &mut rng);
    let tau = config().tau;
    for ((t, &old), &q) in sac.state.q_target.iter().zip(&before).zip(&sac.state.q) {
        assert!((t - ((1.0 - tau) * old + tau * q)).abs() < 1e-15);
    }
    assert_ne!(sac.state.q, before, "the critics moved");
}

#[test]
fn temperature_falls_when_entropy_exceeds_the_target_and_rises_below_it() {
    // A high target (scale −5: H̄ = +10) is above any entropy of this policy: α must rise;
    // a low one (scale 20: H̄ = −40) is below it: α must fall.
    for (scale, rises) in [(-5.0, true), (20.0, false)] {
        let mut rng = StdRng::seed_from_u64(9);
        let cfg = SacConfig { target_entropy_scale: scale, ..config() };
        let mut sac = Sac::<f64>::new(OBS, ACT, &cfg, &mut StdRng::seed_from_u64(10));
        let data = Data::new(&mut rng);
        let before = sac.alpha();
        sac.update(&data.batch(), None, &mut rng);
        assert_eq!(sac.alpha() > before, rises, "scale {scale}: α {before} → {}", sac.alpha());
    }
}

#[test]
fn unit_weights_equal_no_weights_and_zero_weights_drop_samples() {
    let mut rng = StdRng::seed_from_u64(11);
    let sac = learner(12);
    let data = Data::new(&mut rng);
    let y = uniform(&mut rng, N, -1.0, 1.0);
    let grad = |w: Option<&[f64]>| {
        let mut g = vec![0.0; sac.nets.twin_len()];
        let ws = &mut SacWorkspace::default();
        let loss = sac.nets.critic_loss(&sac.state.q, &data.batch(), &y, w, ws, &mut g).loss;
        (loss, g)
    };
    assert_eq!(grad(None), grad(Some(&[1.0; N])));
    let mut w = [1.0; N];
    w[4] = 0.0;
    let (loss_w, _) = grad(Some(&w));
    let (loss_all, _) = grad(None);
    assert!(loss_w < loss_all, "dropping a sample lowers the (1/n)-scaled loss");
}

#[test]
fn the_same_seed_gives_the_same_learner() {
    let run = |seed: u64| {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut sac = learner(seed);
        let data = Data::new(&mut rng);
        for _ in 0..5 {
            sac.update(&data.batch(), None, &mut rng);
        }
        sac.state
    };
    assert_eq!(run(13), run(13));
    assert_ne!(run(13), run(14));
}

#[test]
fn the_nets_have_the_requested_shapes() {
    let nets = SacNets::new(11, 3, &[256, 256]);
    assert_eq!(nets.critic.in_dim(), 14);
    assert_eq!(nets.policy.out_dim(), 6);
    assert_eq!(nets.twin_len(), 2 * (14 * 256 + 256 + 256 * 256 + 256 + 256 + 1));
}

#[test]
fn two_threads_compute_exactly_what_one_does() {
    let run = |threads: usize| {
        let cfg = SacConfig { threads, ..config() };
        let mut rng = StdRng::seed_from_u64(15);
        let mut sac = Sac::<f64>::new(OBS, ACT, &cfg, &mut StdRng::seed_from_u64(16));
        let data = Data::new(&mut rng);
        let stats: Vec<_> = (0..4).map(|_| sac.update(&data.batch(), None, &mut rng)).collect();
        (stats, sac.state)
    };
    assert_eq!(run(1), run(2));
    // At the real size in f32 the products are also split by columns (AVX-512 kernel).
    let (obs, act, n) = (11, 3, 256);
    let run = |threads: usize| {
        let cfg = SacConfig { threads, hidden: vec![256, 256], batch_size: n, ..config() };
        let mut rng = StdRng::seed_from_u64(17);
        let mut sac = Sac::<f32>::new(obs, act, &cfg, &mut StdRng::seed_from_u64(18));
        let mut draw =
            |len: usize| (0..len).map(|_| rng.random_range(-1.0..1.0)).collect::<Vec<f32>>();
        let (o, a, r, o2) = (draw(obs * n), draw(act * n), draw(n), draw(obs * n));
        let d: Vec<f32> = (0..n).map(|i| (i % 7 == 0) as u8 as f32).collect();
        let batch =
            SacBatch { n, obs: &o, actions: &a, rewards: &r, next_obs: &o2, terminated: &d };
        let mut noise = StdRng::seed_from_u64(19);
        let stats: Vec<_> = (0..3).map(|_| sac.update(&batch, None, &mut noise)).collect();
        (stats, sac.state)
    };
    assert_eq!(run(1), run(2));
}

/// The f32 update (AVX-512 GEMM and kernels) against the f64 one (portable code, the one the
/// finite-difference checks cover), from the same parameters and batch: the paths must agree
/// to f32 precision, so a bug on the fast path cannot hide behind the f64 checks.
#[test]
fn the_f32_update_agrees_with_the_f64_update() {
    let (obs, act, n) = (11, 3, 64);
    let cfg = SacConfig { hidden: vec![64, 64], batch_size: n, ..config() };
    let mut rng = StdRng::seed_from_u64(21);
    let mut wide = Sac::<f64>::new(obs, act, &cfg, &mut StdRng::seed_from_u64(22));
    let mut narrow = Sac::<f32>::new(obs, act, &cfg, &mut StdRng::seed_from_u64(22));
    narrow.state.q = to32(&wide.state.q);
    narrow.state.q_target = to32(&wide.state.q_target);
    narrow.state.policy = to32(&wide.state.policy);
    let data: Vec<Vec<f64>> = [obs * n, act * n, n, obs * n]
        .iter()
        .map(|&len| uniform(&mut rng, len, -0.9, 0.9))
        .collect();
    let mut terminated = vec![0.0; n];
    terminated[3] = 1.0;
    let d32: Vec<Vec<f32>> = data.iter().map(|v| to32(v)).collect();
    let t32 = to32(&terminated);
    for step in 0..3 {
        let (b64, b32) = (batch_of(n, &data, &terminated), batch_of(n, &d32, &t32));
        let s64 = wide.update(&b64, None, &mut StdRng::seed_from_u64(30 + step));
        let s32 = narrow.update(&b32, None, &mut StdRng::seed_from_u64(30 + step));
        for (what, a, b) in [
            ("critic loss", s64.critic_loss, s32.critic_loss),
            ("actor loss", s64.actor_loss, s32.actor_loss),
            ("entropy", s64.entropy, s32.entropy),
        ] {
            assert!(
                (a - b).abs() <= 1e-4 * (1.0 + a.abs()),
                "step {step} {what}: f64 {a} vs f32 {b}"
            );
        }
        for (what, a, b) in [
            ("critics", &wide.state.q, &narrow.state.q),
            ("policy", &wide.state.policy, &narrow.state.policy),
        ] {
            let worst =
                a.iter().zip(b.iter()).map(|(x, &y)| (x - y as f64).abs()).fold(0.0, f64::max);
            assert!(worst < 1e-5, "step {step} {what}: parameters differ by {worst:e}");
        }
    }
}

#[test]
fn f32_acting_agrees_with_f64_acting_at_the_trainers_shapes() {
    // Hopper's shapes: the trainer acts on one observation at a time (n = 1), imagination on
    // many; deterministic and sampled, at π's temperature and π_e's.
    let (obs, act) = (11, 3);
    let cfg = SacConfig { hidden: vec![256, 256], batch_size: 256, ..config() };
    let mut wide = Sac::<f64>::new(obs, act, &cfg, &mut StdRng::seed_from_u64(31));
    let mut narrow = Sac::<f32>::new(obs, act, &cfg, &mut StdRng::seed_from_u64(31));
    // Large outputs too: scale the policy so some pre-tanh values saturate.
    for p in wide.state.policy.iter_mut() {
        *p *= 3.0;
    }
    narrow.state.policy = wide.state.policy.iter().map(|&x| x as f32).collect();
    let mut rng = StdRng::seed_from_u64(32);
    for n in [1, 2, 7, 33, 256] {
        let o64 = uniform(&mut rng, obs * n, -3.0, 3.0);
        let o32: Vec<f32> = o64.iter().map(|&x| x as f32).collect();
        for (temperature, noisy) in [(1.0, false), (1.0, true), (10.0, true)] {
            let (mut a64, mut a32) = (vec![0.0f64; act * n], vec![0.0f32; act * n]);
            let (mut r64, mut r32) =
                (StdRng::seed_from_u64(n as u64), StdRng::seed_from_u64(n as u64));
            let (g64, g32): (Option<&mut dyn rand::Rng>, Option<&mut dyn rand::Rng>) =
                if noisy { (Some(&mut r64), Some(&mut r32)) } else { (None, None) };
            wide.act(&o64, n, g64, temperature, &mut a64);
            narrow.act(&o32, n, g32, temperature as f32, &mut a32);
            for (i, (&x, &y)) in a64.iter().zip(&a32).enumerate() {
                assert!(
                    (x - f64::from(y)).abs() < 2e-5,
                    "n {n}, temperature {temperature}, noise {noisy}, action {i}: f64 {x} vs f32 {y}"
                );
            }
        }
    }
}

#[test]
fn f32_gradients_agree_with_f64_gradients_at_the_trainers_shapes() {
    // Hopper's update: 2×256 critics and policy, batch 256, products on two threads (full
    // AVX-512 tiles and the column split). Gradients, not parameters: Adam's first steps are
    // ±lr whatever the gradient's size, so parameters would hide a wrong gradient.
    let (obs, act, n) = (11, 3, 256);
    let nets = SacNets::new(obs, act, &[256, 256]);
    let init = Sac::<f64>::new(
        obs,
        act,
        &SacConfig { hidden: vec![256, 256], ..config() },
        &mut StdRng::seed_from_u64(41),
    );
    let (q64, p64) = (init.state.q.clone(), init.state.policy.clone());
    let (q32, p32) = (to32(&q64), to32(&p64));
    let mut rng = StdRng::seed_from_u64(42);
    // [obs, actions, rewards, next_obs, policy noise]
    let data: Vec<Vec<f64>> = [obs * n, act * n, n, obs * n, act * n]
        .iter()
        .map(|&len| uniform(&mut rng, len, -2.0, 2.0))
        .collect();
    let terminated = vec![0.0; n];
    let d32: Vec<Vec<f32>> = data.iter().map(|v| to32(v)).collect();
    let t32 = to32(&terminated);
    let (batch, b32) = (batch_of(n, &data, &terminated), batch_of(n, &d32, &t32));
    let worst = |a: &[f64], b: &[f32]| {
        let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let diff = a.iter().zip(b).fold(0.0f64, |m, (x, &y)| m.max((x - f64::from(y)).abs()));
        diff / scale
    };
    rewsac_common::nn::with_gemm_threads(2, || {
        let (mut w64, mut w32) = (SacWorkspace::new(true), SacWorkspace::new(true));
        let y: Vec<f64> = data[2].iter().map(|r| 10.0 * r).collect();
        let (mut g64, mut g32) = (vec![0.0; q64.len()], vec![0.0f32; q32.len()]);
        nets.critic_loss(&q64, &batch, &y, None, &mut w64, &mut g64);
        nets.critic_loss(&q32, &b32, &to32(&y), None, &mut w32, &mut g32);
        let e = worst(&g64, &g32);
        assert!(e < 1e-5, "critic gradient: f32 off by {e:e} of the largest component");
        let (mut g64, mut g32) = (vec![0.0; p64.len()], vec![0.0f32; p32.len()]);
        let eps = &data[4];
        nets.actor_loss(&p64, &q64, 0.2, &data[0], n, eps, None, &mut w64, &mut g64);
        nets.actor_loss(&p32, &q32, 0.2, &d32[0], n, &to32(eps), None, &mut w32, &mut g32);
        let e = worst(&g64, &g32);
        assert!(e < 1e-5, "actor gradient: f32 off by {e:e} of the largest component");
    });
}
