//! The paper's six tasks: physics parity with Gymnasium's stepping of the same XML and frame
//! skip, observation layout, reward formulas on hand-built states, horizon, and reset noise.

mod support;

use rand::SeedableRng;
use rand::rngs::StdRng;
use rewsac_common::env::{Task, assets_dir, make_task};
use serde::Deserialize;
use support::{assert_bits_eq, floats, reference};

#[derive(Deserialize)]
struct Physics {
    qpos: Vec<u64>,
    qvel: Vec<u64>,
    steps: Vec<PhysicsStep>,
}

#[derive(Deserialize)]
struct PhysicsStep {
    a: Vec<u64>,
    qpos: Vec<u64>,
    qvel: Vec<u64>,
}

/// (paper task, Gymnasium env whose MujocoEnv steps the same XML, positions left out of obs)
const TASKS: &[(&str, &str, usize)] = &[
    ("HalfCheetah", "HalfCheetah-v5", 1),
    ("Walker2d", "Walker2d-v5", 1),
    ("Hopper", "Hopper-v5", 1),
    ("Swimmer", "Swimmer-v5", 2),
    ("Ant", "Ant-v5", 2),
    ("SlimHumanoid", "Humanoid-v5", 2),
];

fn task(name: &str) -> Box<dyn Task> {
    make_task(name).unwrap_or_else(|e| panic!("{e}"))
}

/// Steps the Rust task and Gymnasium's MujocoEnv through 1000 identical actions; qpos and qvel
/// must agree bit for bit after every step, the observation must be `qpos[skip..] ++ qvel`, and
/// the reported reward must be the task's own `reward(s, a, s')` on its observations.
fn physics_parity(name: &str, gym_env: &str, skip: usize, seed: u64) {
    let mut task = task(name);
    let spec = task.spec().clone();
    let xml = assets_dir().join(spec.xml).display().to_string();
    let args =
        [gym_env.to_string(), xml, spec.frame_skip.to_string(), seed.to_string(), "1000".into()];
    let reference: Physics = reference("physics", &args, name);
    task.reset_to(&floats(&reference.qpos), &floats(&reference.qvel)).unwrap();
    for (t, record) in reference.steps.iter().enumerate() {
        let s = task.observation().to_vec();
        let a = floats(&record.a);
        let step = task.step(&a).unwrap();
        assert_bits_eq(&format!("{name} step {t} qpos"), task.qpos(), &record.qpos);
        assert_bits_eq(&format!("{name} step {t} qvel"), task.qvel(), &record.qvel);
        let expected_obs: Vec<f64> =
            task.qpos()[skip..].iter().chain(task.qvel()).copied().collect();
        assert_eq!(task.observation(), &expected_obs[..], "{name} step {t}: observation layout");
        let r = task.reward(&s, &a, task.observation());
        assert_eq!(
            step.reward.to_bits(),
            r.to_bits(),
            "{name} step {t}: step reward is r(s, a, s')"
        );
        assert!(!step.terminated, "{name}: the paper's tasks never terminate early");
        assert_eq!(step.truncated, t + 1 == 1000, "{name} step {t}: truncation at the horizon");
    }
}

#[test]
fn physics_matches_gymnasium_for_every_paper_task() {
    for (i, (name, gym_env, skip)) in TASKS.iter().enumerate() {
        physics_parity(name, gym_env, *skip, 100 + i as u64);
    }
}

#[test]
fn dimensions_match_the_design_table() {
    let expected = [
        ("HalfCheetah", 17, 6, 5),
        ("Walker2d", 17, 6, 4),
        ("Hopper", 11, 3, 4),
        ("Swimmer", 8, 2, 4),
        ("Ant", 27, 8, 5),
        ("SlimHumanoid", 45, 17, 5),
    ];
    for (name, obs, act, frame_skip) in expected {
        let spec = task(name).spec().clone();
        assert_eq!((spec.obs_dim, spec.act_dim, spec.frame_skip), (obs, act, frame_skip), "{name}");
        assert_eq!(spec.horizon, 1000, "{name}");
        assert!(spec.model_functions_exact, "{name}");
    }
}

/// `s'` of `dim` zeros with the given entries set.
fn state(dim: usize, entries: &[(usize, f64)]) -> Vec<f64> {
    let mut s = vec![0.0; dim];
    for &(i, v) in entries {
        s[i] = v;
    }
    s
}

#[test]
fn rewards_follow_the_design_formulas_on_hand_built_states() {
    let s = vec![0.0; 45];
    // HalfCheetah: s'[8] − 0.1‖a‖²
    let t = task("HalfCheetah");
    let r = t.reward(&s[..17], &[0.5; 6], &state(17, &[(8, 2.0), (0, 9.0)]));
    assert_eq!(r, 2.0 - 0.1 * 1.5);
    // Walker2d: s'[8] − 3(s'[0]−1.3)² − 0.1‖a‖² + 1
    let t = task("Walker2d");
    let r = t.reward(&s[..17], &[0.5; 6], &state(17, &[(8, 1.5), (0, 1.0)]));
    assert!((r - (1.5 - 3.0 * 0.09 - 0.15 + 1.0)).abs() < 1e-12, "{r}");
    // Hopper: s'[5] − 3(s'[0]−1.3)² − 0.1‖a‖² + 1
    let t = task("Hopper");
    let r = t.reward(&s[..11], &[1.0, -1.0, 0.0], &state(11, &[(5, 2.0), (0, 1.6)]));
    assert!((r - (2.0 - 3.0 * 0.09 - 0.2 + 1.0)).abs() < 1e-12, "{r}");
    // Swimmer: s'[3] − 0.0001‖a‖²
    let t = task("Swimmer");
    let r = t.reward(&s[..8], &[1.0, 1.0], &state(8, &[(3, 0.25), (2, 7.0)]));
    assert_eq!(r, 0.25 - 0.0002);
    // Ant: s'[13] − 3(s'[0]−0.57)² − 0.1‖a‖² + 1
    let t = task("Ant");
    let r = t.reward(&s[..27], &[0.5; 8], &state(27, &[(13, 1.0), (0, 0.77)]));
    assert!((r - (1.0 - 3.0 * 0.04 - 0.2 + 1.0)).abs() < 1e-12, "{r}");
    // SlimHumanoid: (0.25/0.015)·s'[22] − 0.1‖a‖² + 5·[1 ≤ s'[0] ≤ 2]
    let t = task("SlimHumanoid");
    let a = [0.1; 17];
    for (z, alive) in [(0.99, 0.0), (1.0, 5.0), (1.5, 5.0), (2.0, 5.0), (2.01, 0.0)] {
        let r = t.reward(&s, &a, &state(45, &[(22, 0.3), (0, z)]));
        let expected = (0.25 / 0.015) * 0.3 - 0.1 * 17.0 * 0.01 + alive;
        assert!((r - expected).abs() < 1e-12, "SlimHumanoid z={z}: {r} vs {expected}");
    }
    for (name, _, _) in TASKS {
        assert!(!task(name).is_terminal(&vec![f64::NAN; 45][..task(name).spec().obs_dim]));
    }
}

#[test]
fn observation_layout_on_a_hand_built_state() {
    for (name, _, skip) in TASKS {
        let mut t = task(name);
        let nq = t.qpos().len();
        let nv = t.qvel().len();
        let mut qpos: Vec<f64> = (0..nq).map(|i| 0.01 * i as f64).collect();
        let qvel: Vec<f64> = (0..nv).map(|i| -0.02 * i as f64).collect();
        if nq != nv {
            // A free-joint root (Ant, SlimHumanoid): qpos[3..7] is a unit quaternion.
            qpos[3..7].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        }
        let obs = t.reset_to(&qpos, &qvel).unwrap().to_vec();
        let expected: Vec<f64> = qpos[*skip..].iter().chain(&qvel).copied().collect();
        assert_eq!(obs, expected, "{name}");
    }
}

#[test]
fn resets_are_seeded_and_within_the_noise_bounds() {
    // (task, qpos noise half-width) for the uniform-noise tasks
    for (name, c) in
        [("Hopper", 0.005), ("Walker2d", 0.005), ("Swimmer", 0.1), ("SlimHumanoid", 0.01)]
    {
        let mut t = task(name);
        let init_q = t.qpos().to_vec();
        let init_v = t.qvel().to_vec();
        let a = t.reset(&mut StdRng::seed_from_u64(5)).to_vec();
        let (q, v) = (t.qpos().to_vec(), t.qvel().to_vec());
        let b = t.reset(&mut StdRng::seed_from_u64(5)).to_vec();
        let c2 = t.reset(&mut StdRng::seed_from_u64(6)).to_vec();
        assert_eq!(a, b, "{name}: same seed, same reset");
        assert_ne!(a, c2, "{name}: another seed, another reset");
        assert!(q.iter().zip(&init_q).all(|(x, x0)| (x - x0).abs() <= c), "{name}: qpos noise");
        assert!(v.iter().zip(&init_v).all(|(x, x0)| (x - x0).abs() <= c), "{name}: qvel noise");
        assert!(q.iter().zip(&init_q).any(|(x, x0)| x != x0), "{name}: noise is applied");
        assert_eq!(t.elapsed_steps(), 0);
    }
    // HalfCheetah and Ant: qvel + 0.1·N(0, 1): unbounded, but its spread is about 0.1.
    for name in ["HalfCheetah", "Ant"] {
        let mut t = task(name);
        let mut rng = StdRng::seed_from_u64(9);
        let mut sq = 0.0;
        let mut n = 0.0;
        for _ in 0..200 {
            t.reset(&mut rng);
            for v in t.qvel() {
                sq += v * v;
                n += 1.0;
            }
        }
        let std = (sq / n).sqrt();
        assert!((std - 0.1).abs() < 0.01, "{name}: qvel reset std {std}");
    }
}
