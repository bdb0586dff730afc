//! Imaginary transition sets: shapes, where the next input comes from, rewards and terminals
//! from the task's functions, terminal branches stop, replayed actions are the buffer's, and
//! the features' standard deviations.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::algo::imagine::{Actions, Imaginer, Rollouts, TransitionSets};
use rewsac_common::algo::model::DynamicsModel;
use rewsac_common::algo::sac::Sac;
use rewsac_common::config::{ModelConfig, SacConfig};
use rewsac_common::env::{Task, make_task};

const M: usize = 2;
const H: usize = 4;

fn model(task: &dyn Task, seed: u64) -> DynamicsModel {
    let cfg = ModelConfig {
        members: 3,
        elites: 2,
        hidden: vec![16, 16],
        lr: 1e-3,
        weight_decay: vec![0.0; 3],
        batch_size: 32,
        holdout_ratio: 0.2,
        max_holdout: 100,
        patience: 2,
        improvement: 0.01,
        max_epochs: 2,
        bound_penalty: 0.01,
        train_every: 1,
        threads: 1,
    };
    let s = task.spec();
    DynamicsModel::new(s.obs_dim, s.act_dim, &cfg, &mut StdRng::seed_from_u64(seed))
}

/// `n` start states: observations after a few random steps from reset.
fn starts(task: &mut dyn Task, n: usize, rng: &mut StdRng) -> Vec<f32> {
    let mut out = Vec::new();
    let spec = task.spec().clone();
    for _ in 0..n {
        task.reset(rng);
        let a: Vec<f64> = (0..spec.act_dim)
            .map(|i| rng.random_range(spec.action_low[i]..spec.action_high[i]))
            .collect();
        task.step(&a).unwrap();
        out.extend(task.observation().iter().map(|&x| x as f32));
    }
    out
}

fn random_actions(n: usize, act: usize, rng: &mut StdRng) -> Vec<f32> {
    (0..n * H * act).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

fn std(values: &[f64]) -> f64 {
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64).sqrt()
}

#[test]
fn sets_have_their_shapes_follow_a_sampled_next_state_and_use_the_tasks_reward() {
    let mut rng = StdRng::seed_from_u64(1);
    let mut task = make_task("HalfCheetah").unwrap();
    let model = model(task.as_ref(), 2);
    let (obs, act) = (task.spec().obs_dim, task.spec().act_dim);
    let n = 5;
    let s0 = starts(task.as_mut(), n, &mut rng);
    let seq = random_actions(n, act, &mut rng);
    let mut sets = TransitionSets::default();
    Imaginer::default().rollout(
        Rollouts { model: &model, task: task.as_ref(), horizon: H, per_member: M },
        &s0,
        Actions::Replayed(&seq),
        &mut rng,
        &mut sets,
    );

    let k = M * 3;
    // HalfCheetah never terminates: every rollout runs H steps.
    assert_eq!(sets.len(), n * H);
    assert_eq!(
        (sets.samples, sets.states.len(), sets.actions.len()),
        (k, obs * n * H, act * n * H)
    );
    assert_eq!((sets.rewards.len(), sets.next_states.len()), (k * n * H, obs * k * n * H));
    assert_eq!(sets.features.len(), TransitionSets::feature_dim(obs, act) * n * H);
    assert!(sets.terminals.iter().all(|&t| t == 0.0));
    let set_of = |rollout: usize, depth: usize| {
        (0..sets.len())
            .find(|&i| sets.rollout[i] as usize == rollout && sets.depth[i] as usize == depth)
            .unwrap()
    };
    let (mut a64, mut s64, mut n64) = (vec![0.0; act], vec![0.0; obs], vec![0.0; obs]);
    for r in 0..n {
        let first = set_of(r, 0);
        assert_eq!(
            &sets.states[first * obs..(first + 1) * obs],
            &s0[r * obs..(r + 1) * obs],
            "depth 0 is the start"
        );
        for h in 0..H {
            let i = set_of(r, h);
            let action = &sets.actions[i * act..(i + 1) * act];
            assert_eq!(action, &seq[(r * H + h) * act..(r * H + h + 1) * act], "replayed action");
            let nexts = &sets.next_states[i * obs * k..(i + 1) * obs * k];
            if h + 1 < H {
                let j = set_of(r, h + 1);
                let next_input = &sets.states[j * obs..(j + 1) * obs];
                assert!(
                    nexts.chunks_exact(obs).any(|c| c == next_input),
                    "the next input is one of the M·B samples"
                );
            }
            // Rewards are the task's r(ŝ, a, ŝ^{bm}) on the applied action.
            let state = &sets.states[i * obs..(i + 1) * obs];
            s64.iter_mut().zip(state).for_each(|(d, &v)| *d = v as f64);
            task.spec().action_from_unit(action, &mut a64);
            let mut rewards = Vec::new();
            for q in 0..k {
                n64.iter_mut()
                    .zip(&nexts[q * obs..(q + 1) * obs])
                    .for_each(|(d, &v)| *d = v as f64);
                let expected = task.reward(&s64, &a64, &n64) as f32;
                assert_eq!(sets.rewards[i * k + q], expected);
                rewards.push(expected as f64);
            }
            // Features: [ŝ, a, std(r̂), std(ŝ') per dimension], population std.
            let f = &sets.features[i * (2 * obs + act + 1)..(i + 1) * (2 * obs + act + 1)];
            assert_eq!(&f[..obs], state);
            assert_eq!(&f[obs..obs + act], action);
            assert!((f[obs + act] as f64 - std(&rewards)).abs() < 1e-4 * (1.0 + std(&rewards)));
            for d in 0..obs {
                let column: Vec<f64> = (0..k).map(|q| nexts[q * obs + d] as f64).collect();
                let got = f[obs + act + 1 + d] as f64;
                assert!((got - std(&column)).abs() < 1e-4 * (1.0 + std(&column)), "dimension {d}");
            }
        }
    }
}

#[test]
fn a_rollout_stops_after_a_terminal_state() {
    let mut rng = StdRng::seed_from_u64(3);
    let mut task = make_task("Hopper-v5").unwrap();
    let model = model(task.as_ref(), 4);
    let obs = task.spec().obs_dim;
    let n = 6;
    // Torso height 5 below the healthy range: every sampled next state is terminal.
    let mut s0 = starts(task.as_mut(), n, &mut rng);
    for r in 0..n {
        s0[r * obs] = -5.0;
    }
    let seq = random_actions(n, task.spec().act_dim, &mut rng);
    let mut sets = TransitionSets::default();
    Imaginer::default().rollout(
        Rollouts { model: &model, task: task.as_ref(), horizon: H, per_member: M },
        &s0,
        Actions::Replayed(&seq),
        &mut rng,
        &mut sets,
    );
    assert_eq!(sets.len(), n, "one set per rollout, then the branch stops");
    assert!(sets.depth.iter().all(|&d| d == 0));
    assert!(sets.terminals.iter().all(|&t| t == 1.0));
    // From healthy starts, rollouts that end early end on a set with a terminal sample.
    let s0 = starts(task.as_mut(), n, &mut rng);
    Imaginer::default().rollout(
        Rollouts { model: &model, task: task.as_ref(), horizon: H, per_member: M },
        &s0,
        Actions::Replayed(&seq),
        &mut rng,
        &mut sets,
    );
    let k = sets.samples;
    for r in 0..n as u32 {
        let mine: Vec<usize> = (0..sets.len()).filter(|&i| sets.rollout[i] == r).collect();
        let depths: Vec<u32> = mine.iter().map(|&i| sets.depth[i]).collect();
        assert_eq!(
            depths,
            (0..mine.len() as u32).collect::<Vec<_>>(),
            "depths 0, 1, … without gaps"
        );
        if mine.len() < H {
            let last = *mine.last().unwrap();
            assert!(
                sets.terminals[last * k..(last + 1) * k].contains(&1.0),
                "rollout {r} stopped without a terminal sample"
            );
        }
    }
}

#[test]
fn explore_rollouts_are_reproducible_by_seed() {
    let mut task = make_task("HalfCheetah").unwrap();
    let model = model(task.as_ref(), 5);
    let spec = task.spec().clone();
    let s0 = starts(task.as_mut(), 4, &mut StdRng::seed_from_u64(6));
    let cfg = SacConfig {
        hidden: vec![16],
        lr: 1e-3,
        batch_size: 8,
        gamma: 0.99,
        tau: 0.005,
        init_alpha: 1.0,
        target_entropy_scale: 1.0,
        random_steps: 0,
        updates_per_step: 1,
        squash_epsilon: 1e-6,
        threads: 1,
    };
    let run = |seed: u64| {
        let mut sac =
            Sac::<f32>::new(spec.obs_dim, spec.act_dim, &cfg, &mut StdRng::seed_from_u64(7));
        let mut sets = TransitionSets::default();
        let actions = Actions::Explore { sac: &mut sac, temperature: 10.0 };
        Imaginer::default().rollout(
            Rollouts { model: &model, task: task.as_ref(), horizon: H, per_member: M },
            &s0,
            actions,
            &mut StdRng::seed_from_u64(seed),
            &mut sets,
        );
        sets
    };
    let (a, b, c) = (run(8), run(8), run(9));
    assert_eq!(a, b);
    assert_ne!(a.actions, c.actions);
    assert!(a.actions.iter().all(|x| (-1.0..=1.0).contains(x)));
}
