//! The weight network learns what the paper says it should: in a constructed case where the
//! imaginary sets of one region of state space carry corrupted rewards, a few hundred meta
//! steps (alternating with SAC updates on the reweighted sets, as Algorithm 1 does) drive
//! those sets' weights well below the consistent ones'. Also: the initial weights, their
//! range, that a meta step repeats exactly, and how each optimiser steps `θ_w`.

use rand::rngs::StdRng;
use rand::{Rng, RngExt, SeedableRng};
use rewsac_common::algo::imagine::TransitionSets;
use rewsac_common::algo::reweight::{MetaStats, ReweightState, Reweighter};
use rewsac_common::algo::sac::{Sac, SacBatch};
use rewsac_common::config::{
    Overrides, Preset, ReweightConfig, SacConfig, WeightOptimizer, resolve,
};
use rewsac_common::nn::Adam;
use rewsac_common::replay::{Batch, ReplayBuffer, Transition};

const OBS: usize = 2;
const ACT: usize = 1;
/// Transitions per set.
const S: usize = 4;
/// The corruption: rewards of sets with `s[0] > 0` are shifted by this much.
const SHIFT: f32 = 3.0;

/// The true system: `s'[0] = s[0] + 0.1 a`, `s'[1] = 0.9 s[1]`, `r = −‖s'‖²`.
fn step(s: &[f32], a: f32) -> ([f32; OBS], f32) {
    let next = [s[0] + 0.1 * a, 0.9 * s[1]];
    (next, -(next[0] * next[0] + next[1] * next[1]))
}

fn configs() -> (SacConfig, ReweightConfig) {
    let smoke = resolve(Preset::Smoke, &Overrides::default()).map_err(|e| e.to_string());
    let smoke = smoke.unwrap_or_else(|e| panic!("{e}"));
    (SacConfig { hidden: vec![32, 32], batch_size: 64, ..smoke.sac }, smoke.reweight)
}

fn replay(rng: &mut StdRng) -> ReplayBuffer {
    let mut replay = ReplayBuffer::new(OBS, ACT, 4000).map_err(|e| e.to_string()).unwrap();
    for _ in 0..4000 {
        let s = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let a = rng.random_range(-1.0f32..1.0);
        let (next, reward) = step(&s, a);
        let t = Transition {
            obs: &s,
            action: &[a],
            reward,
            next_obs: &next,
            terminated: false,
            truncated: false,
        };
        replay.push(t).map_err(|e| e.to_string()).unwrap();
    }
    replay
}

/// `n` one-step rollouts from uniform states: each set's `S` next states scatter around the
/// true one; sets with `s[0] > 0` have every reward shifted by `SHIFT`.
fn sets(n: usize, rng: &mut dyn Rng) -> TransitionSets {
    let mut out = TransitionSets { obs_dim: OBS, act_dim: ACT, samples: S, ..Default::default() };
    for k in 0..n {
        let s = [rng.random_range(-1.0f32..1.0), rng.random_range(-1.0f32..1.0)];
        let a = rng.random_range(-1.0f32..1.0);
        let (next, reward) = step(&s, a);
        let shift = if s[0] > 0.0 { SHIFT } else { 0.0 };
        out.states.extend_from_slice(&s);
        out.actions.push(a);
        let mut nexts = Vec::new();
        for _ in 0..S {
            let jitter = [rng.random_range(-0.02f32..0.02), rng.random_range(-0.02f32..0.02)];
            let sample = [next[0] + jitter[0], next[1] + jitter[1]];
            nexts.push(sample);
            out.next_states.extend_from_slice(&sample);
            out.rewards.push(reward + shift);
            out.terminals.push(0.0);
        }
        out.rollout.push(k as u32);
        out.depth.push(0);
        // Features [s, a, std r, std s' per dimension], as the imaginer writes them.
        out.features.extend_from_slice(&s);
        out.features.push(a);
        out.features.push(0.0);
        for j in 0..OBS {
            let mean = nexts.iter().map(|x| x[j]).sum::<f32>() / S as f32;
            let var = nexts.iter().map(|x| (x[j] - mean).powi(2)).sum::<f32>() / S as f32;
            out.features.push(var.sqrt());
        }
    }
    out
}

/// Mean weights of the corrupted (`s[0] > 0`) and the consistent sets.
fn mean_weights(sets: &TransitionSets, weights: &[f32]) -> (f32, f32) {
    let (mut sum, mut count) = ([0.0; 2], [0.0; 2]);
    for (i, &w) in weights.iter().enumerate() {
        let corrupted = usize::from(sets.states[i * OBS] <= 0.0);
        sum[corrupted] += w;
        count[corrupted] += 1.0;
    }
    (sum[0] / count[0], sum[1] / count[1])
}

/// The sets as a SAC minibatch (each transition reads its set's `ŝ`, `a`), with every
/// transition's weight.
struct Flat {
    obs: Vec<f32>,
    actions: Vec<f32>,
    weights: Vec<f32>,
}

fn flatten(sets: &TransitionSets, weights: &[f32]) -> Flat {
    let mut f = Flat { obs: Vec::new(), actions: Vec::new(), weights: Vec::new() };
    for (i, &w) in weights.iter().enumerate() {
        for _ in 0..S {
            f.obs.extend_from_slice(&sets.states[i * OBS..(i + 1) * OBS]);
            f.actions.push(sets.actions[i]);
            f.weights.push(w);
        }
    }
    f
}

#[test]
fn meta_steps_drive_corrupted_sets_below_consistent_ones() {
    let mut rng = StdRng::seed_from_u64(11);
    let (sac_config, reweight) = configs();
    let mut sac = Sac::<f32>::new(OBS, ACT, &sac_config, &mut rng);
    let mut reweighter = Reweighter::new(OBS, ACT, &reweight, &mut rng);
    let replay = replay(&mut rng);
    let (mut real, mut weights) = (Batch::default(), Vec::new());

    let probe = sets(400, &mut rng);
    reweighter.observe(&probe);
    reweighter.score(&probe, &mut weights).map_err(|e| e.to_string()).unwrap();
    let (bad0, good0) = mean_weights(&probe, &weights);
    let sigma3 = 1.0 / (1.0 + (-3.0f32).exp());
    assert!((bad0 - sigma3).abs() < 0.05 && (good0 - sigma3).abs() < 0.05, "{bad0} {good0}");

    for _ in 0..300 {
        let meta_sets = sets(32, &mut rng);
        replay.sample(64, &mut rng, &mut real).map_err(|e| e.to_string()).unwrap();
        let stats = reweighter.meta_step(&sac, &meta_sets, &real, &mut rng);
        assert!(stats.is_ok_and(|s| s.objective.is_finite()));
        // The learner's K updates on the reweighted training sets, then one real update.
        let train = sets(64, &mut rng);
        reweighter.score(&train, &mut weights).map_err(|e| e.to_string()).unwrap();
        let f = flatten(&train, &weights);
        let batch = SacBatch {
            n: train.len() * S,
            obs: &f.obs,
            actions: &f.actions,
            rewards: &train.rewards,
            next_obs: &train.next_states,
            terminated: &train.terminals,
        };
        sac.update(&batch, Some(&f.weights), &mut rng);
        replay.sample(64, &mut rng, &mut real).map_err(|e| e.to_string()).unwrap();
        sac.update(&SacBatch::from(&real), None, &mut rng);
    }

    reweighter.score(&probe, &mut weights).map_err(|e| e.to_string()).unwrap();
    assert!(weights.iter().all(|&w| w > 0.0 && w < 1.0));
    let (bad, good) = mean_weights(&probe, &weights);
    println!("mean weights: corrupted {bad0:.3} → {bad:.3}, consistent {good0:.3} → {good:.3}");
    assert!(bad < good - 0.3, "corrupted sets {bad:.3}, consistent {good:.3}");
}

/// One meta step of a fresh SAC learner and weight network drawn from `seed` with `reweight`:
/// the weight learner's state before it, what it measured, and the learner after it.
fn one_meta_step(seed: u64, reweight: &ReweightConfig) -> (ReweightState, MetaStats, Reweighter) {
    let mut rng = StdRng::seed_from_u64(seed);
    let (sac_config, _) = configs();
    let sac = Sac::<f32>::new(OBS, ACT, &sac_config, &mut rng);
    let mut reweighter = Reweighter::new(OBS, ACT, reweight, &mut rng);
    let replay = replay(&mut rng);
    let mut real = Batch::default();
    replay.sample(64, &mut rng, &mut real).map_err(|e| e.to_string()).unwrap();
    let meta_sets = sets(16, &mut rng);
    let before = reweighter.state.clone();
    let stats = reweighter.meta_step(&sac, &meta_sets, &real, &mut rng).map_err(|e| e.to_string());
    (before, stats.unwrap(), reweighter)
}

/// The same seed gives the same meta step, bit for bit.
#[test]
fn a_meta_step_repeats_exactly() {
    let run = || {
        let (_, stats, reweighter) = one_meta_step(5, &configs().1);
        (stats, reweighter.state)
    };
    let (a, b) = (run(), run());
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
    assert!(a.0.grad_norm > 0.0);
}

/// `reweight.optimizer = "sgd"` steps `θ_w` by Algorithm 1's `θ_w − μ_w ∇J_meta` exactly;
/// `"adam"` by Adam on the same gradient; both start from the same `θ_w` and draw the same
/// gradient, and they move it differently.
#[test]
fn each_optimizer_steps_along_the_meta_gradient() {
    let step_with = |optimizer: WeightOptimizer| {
        let reweight = ReweightConfig { optimizer, lr: 0.5, ..configs().1 };
        let (before, stats, reweighter) = one_meta_step(9, &reweight);
        assert!(stats.grad_norm > 0.0);
        (before, reweighter.gradient().to_vec(), reweighter.state)
    };
    let (before, g, sgd) = step_with(WeightOptimizer::Sgd);
    let expected: Vec<f32> = before.theta_w.iter().zip(&g).map(|(&t, &g)| t - 0.5 * g).collect();
    assert_eq!(sgd.theta_w, expected, "θ_w ← θ_w − μ_w ∇J_meta");
    assert_eq!(sgd.adam, before.adam, "SGD leaves Adam's moments alone");

    let (before_adam, g_adam, adam) = step_with(WeightOptimizer::Adam);
    assert_eq!((&before_adam.theta_w, &g_adam), (&before.theta_w, &g), "the same gradient");
    let mut reference: Adam<f32> = before.adam.clone();
    let mut theta = before.theta_w.clone();
    reference.step(&mut theta, &g);
    assert_eq!(adam.theta_w, theta, "Adam's step on ∇J_meta");
    assert_ne!(adam.theta_w, sgd.theta_w);
}

/// Feature rows that do not fit the sets are an error naming both sizes, not a panic.
#[test]
fn mismatched_features_are_a_clear_error() {
    use rewsac_common::algo::pool::SetScorer;
    let mut rng = StdRng::seed_from_u64(2);
    let (_, reweight) = configs();
    let mut reweighter = Reweighter::new(OBS, ACT, &reweight, &mut rng);
    let mut weights = Vec::new();
    let err = SetScorer::score(&mut reweighter, &[0.0; 5], &[0, 0], &[0, 1], &mut weights);
    let message = err.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(message.contains("5 feature values for 2 sets of 6 features"), "{message}");
}
