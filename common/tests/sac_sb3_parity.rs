//! Three SAC updates against Stable-Baselines3's `SAC.train()` in f64: the same initial
//! weights, minibatches and noise must give the same parameters, losses and temperature to
//! rounding. The reference values were computed by SB3 itself
//! (`deploy/peers/sb3_sac_update_fixture.py` writes `reference/sb3_sac_update.json`); the inputs
//! are closed-form functions of their index, rebuilt here exactly as the script builds them.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rewsac_common::algo::sac::{Sac, SacBatch};
use rewsac_common::config::SacConfig;
use serde::Deserialize;

const FIXTURE: &str = include_str!("reference/sb3_sac_update.json");

#[derive(Deserialize)]
struct Salts {
    critic1: i64,
    critic2: i64,
    policy: i64,
    obs: i64,
    actions: i64,
    rewards: i64,
    next_obs: i64,
    terminated: i64,
    eps: i64,
    eps_next: i64,
}

#[derive(Deserialize)]
struct Step {
    critic_loss: f64,
    actor_loss: f64,
    alpha: f64,
}

#[derive(Deserialize)]
struct Fixture {
    obs_dim: usize,
    act_dim: usize,
    hidden: Vec<usize>,
    n: usize,
    salts: Salts,
    steps: Vec<Step>,
    q: Vec<f64>,
    q_target: Vec<f64>,
    policy: Vec<f64>,
    log_alpha: f64,
}

/// `u(k, salt) = ((k·7919 + salt·104729) mod 2000) / 1000 − 1` for `k` in `start..start + n`.
fn u(n: usize, salt: i64, start: usize) -> Vec<f64> {
    (start..start + n)
        .map(|k| ((k as i64 * 7919 + salt * 104_729) % 2000) as f64 / 1000.0 - 1.0)
        .collect()
}

fn noise(n: usize, salt: i64, start: usize) -> Vec<f64> {
    let (a, b, c) = (u(n, salt, start), u(n, salt + 1, start), u(n, salt + 2, start));
    a.iter().zip(&b).zip(&c).map(|((a, b), c)| (a + b + c) * 1.2).collect()
}

/// An MLP's initial flat parameters: each layer's values `u / √fan_in`, in layout order.
fn initial(dims: &[usize], salt: i64) -> Vec<f64> {
    let mut out = Vec::new();
    for d in dims.windows(2) {
        let n = d[0] * d[1] + d[1];
        out.extend(u(n, salt, out.len()).iter().map(|x| x / (d[0] as f64).sqrt()));
    }
    out
}

fn max_rel(ours: &[f64], sb3: &[f64]) -> f64 {
    assert_eq!(ours.len(), sb3.len());
    let scale = sb3.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    ours.iter().zip(sb3).fold(0.0f64, |m, (a, b)| m.max((a - b).abs())) / scale
}

#[test]
fn three_updates_match_stable_baselines3() {
    let f: Fixture = serde_json::from_str(FIXTURE).expect("the fixture parses");
    let (obs, act, n) = (f.obs_dim, f.act_dim, f.n);
    let config = SacConfig {
        hidden: f.hidden.clone(),
        lr: 3e-4,
        batch_size: n,
        gamma: 0.99,
        tau: 0.005,
        init_alpha: 1.0,
        target_entropy_scale: 1.0,
        random_steps: 0,
        updates_per_step: 1,
        squash_epsilon: 1e-6,
        threads: 1,
    };
    let mut sac = Sac::<f64>::new(obs, act, &config, &mut StdRng::seed_from_u64(0));
    let critic_dims: Vec<usize> =
        std::iter::once(obs + act).chain(f.hidden.iter().copied()).chain([1]).collect();
    let policy_dims: Vec<usize> =
        std::iter::once(obs).chain(f.hidden.iter().copied()).chain([2 * act]).collect();
    let q: Vec<f64> =
        [initial(&critic_dims, f.salts.critic1), initial(&critic_dims, f.salts.critic2)].concat();
    assert_eq!(q.len(), sac.state.q.len(), "critic layout");
    sac.state.q_target.clone_from(&q);
    sac.state.q = q;
    sac.state.policy = initial(&policy_dims, f.salts.policy);
    assert_eq!(sac.state.policy.len(), f.policy.len(), "policy layout");

    let s = &f.salts;
    for (k, expected) in f.steps.iter().enumerate() {
        let col = |salt, width: usize| u(width * n, salt, k * width * n);
        let observations = col(s.obs, obs);
        let actions = col(s.actions, act);
        let rewards: Vec<f64> = col(s.rewards, 1).iter().map(|r| 2.0 * r).collect();
        let next_obs = col(s.next_obs, obs);
        let terminated: Vec<f64> =
            col(s.terminated, 1).iter().map(|&x| if x > 0.6 { 1.0 } else { 0.0 }).collect();
        let batch = SacBatch {
            n,
            obs: &observations,
            actions: &actions,
            rewards: &rewards,
            next_obs: &next_obs,
            terminated: &terminated,
        };
        let eps = noise(act * n, s.eps, k * act * n);
        let eps_next = noise(act * n, s.eps_next, k * act * n);
        let stats = sac.update_with_noise(&batch, None, &eps_next, &eps);
        for (what, ours, sb3) in [
            ("critic loss", stats.critic_loss, expected.critic_loss),
            ("actor loss", stats.actor_loss, expected.actor_loss),
            ("alpha", stats.alpha, expected.alpha),
        ] {
            let rel = (ours - sb3).abs() / sb3.abs();
            assert!(rel < 1e-12, "update {}: {what} {ours} vs SB3 {sb3} (rel {rel:e})", k + 1);
        }
    }
    for (what, ours, sb3) in [
        ("critics", &sac.state.q, &f.q),
        ("target critics", &sac.state.q_target, &f.q_target),
        ("policy", &sac.state.policy, &f.policy),
        ("log alpha", &vec![sac.state.log_alpha], &vec![f.log_alpha]),
    ] {
        let rel = max_rel(ours, sb3);
        assert!(rel < 1e-10, "after 3 updates, {what} differ from SB3's: max rel {rel:e}");
    }
}
