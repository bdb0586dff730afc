//! Gymnasium parity: every v5 task against Python Gymnasium 1.4.0, bit for bit.
//!
//! Python resets with a seed, draws uniform f64 actions inside `ctrlrange`, and resets again at
//! every termination or truncation. Rust starts each episode from Python's qpos/qvel and takes
//! the same actions; observations, rewards and both flags must be identical. 1200 steps cover
//! HalfCheetah's and Swimmer's truncation at 1000; the others terminate many times.

mod support;

use rewsac_common::env::make_task;
use serde::Deserialize;
use support::{assert_bits_eq, floats, reference};

#[derive(Deserialize)]
struct Episodes {
    segments: Vec<Segment>,
}

#[derive(Deserialize)]
struct Segment {
    qpos: Vec<u64>,
    qvel: Vec<u64>,
    obs: Vec<u64>,
    steps: Vec<StepRecord>,
}

#[derive(Deserialize)]
struct StepRecord {
    a: Vec<u64>,
    obs: Vec<u64>,
    r: u64,
    term: bool,
    trunc: bool,
}

const STEPS: usize = 1200;

fn check_task(name: &str, seed: u64) {
    let reference: Episodes =
        reference("episodes", &[name.to_string(), seed.to_string(), STEPS.to_string()], name);
    let mut task = make_task(name).unwrap_or_else(|e| panic!("{e}"));
    let (mut steps, mut terminations, mut truncations) = (0, 0, 0);
    let exact = task.spec().model_functions_exact;
    for (e, segment) in reference.segments.iter().enumerate() {
        let obs = task.reset_to(&floats(&segment.qpos), &floats(&segment.qvel)).unwrap();
        assert_bits_eq(&format!("{name} episode {e} reset observation"), obs, &segment.obs);
        for (t, record) in segment.steps.iter().enumerate() {
            let at = format!("{name} episode {e} step {t}");
            let step = task.step(&floats(&record.a)).unwrap_or_else(|err| panic!("{at}: {err}"));
            assert_bits_eq(&format!("{at} observation"), task.observation(), &record.obs);
            assert_bits_eq(&format!("{at} reward"), &[step.reward], &[record.r]);
            assert_eq!(step.terminated, record.term, "{at}: terminated");
            assert_eq!(step.truncated, record.trunc, "{at}: truncated");
            if exact {
                assert_eq!(
                    task.is_terminal(task.observation()),
                    step.terminated,
                    "{at}: is_terminal"
                );
            }
            steps += 1;
            terminations += step.terminated as usize;
            truncations += step.truncated as usize;
        }
    }
    assert_eq!(steps, STEPS, "{name}: every reference step was replayed");
    assert!(terminations + truncations >= 1, "{name}: the run must end at least one episode");
    eprintln!(
        "{name}: {steps} steps, {terminations} terminations, {truncations} truncations, bit-identical"
    );
}

#[test]
fn half_cheetah_v5() {
    check_task("HalfCheetah-v5", 11);
}

#[test]
fn hopper_v5() {
    check_task("Hopper-v5", 12);
}

#[test]
fn walker2d_v5() {
    check_task("Walker2d-v5", 13);
}

#[test]
fn ant_v5() {
    check_task("Ant-v5", 14);
}

#[test]
fn swimmer_v5() {
    check_task("Swimmer-v5", 15);
}

#[test]
fn humanoid_v5() {
    check_task("Humanoid-v5", 16);
}

#[test]
fn inverted_pendulum_v5() {
    check_task("InvertedPendulum-v5", 17);
}
