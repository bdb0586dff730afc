//! Env steps/s of every task against raw MuJoCo stepping of the same model.
//!
//! For each task: one dry run records the action sequence (uniform in the bounds, seeded) and
//! the state of every reset. Then, alternating and repeated, the same work is timed twice:
//! `task.step` (validation, clipping, ctrl write, frame_skip × mj_step, rnePostConstraint where
//! the observation needs it, observation, reward, termination) and the raw loop (ctrl write and
//! frame_skip × mj_step on a bare MjData), both resetting to the same states at the same steps.
//! Prints min and median env steps/s of each, and the task's overhead over raw stepping.
//!
//! `cargo bench -p rewsac-common --bench env_step [-- STEPS REPS [TASK...]]`
//! (pin it with `taskset -c 1` for steadier numbers).

use std::sync::Arc;
use std::time::Instant;

use mujoco_rs::prelude::*;
use rand::RngExt;
use rewsac_common::env::{Task, assets_dir, make_task, task_names};
use rewsac_common::rng::{Role, stream};

struct Workload {
    actions: Vec<f64>,
    /// (step index at which to reset, qpos, qvel)
    resets: Vec<(usize, Vec<f64>, Vec<f64>)>,
}

fn record(task: &mut dyn Task, steps: usize) -> Workload {
    let spec = task.spec().clone();
    let mut rng = stream(0, Role::Actor, 0);
    let mut reset_rng = stream(0, Role::Reset, 0);
    let mut actions = Vec::with_capacity(steps * spec.act_dim);
    for _ in 0..steps {
        for i in 0..spec.act_dim {
            actions.push(rng.random_range(spec.action_low[i]..=spec.action_high[i]));
        }
    }
    task.reset(&mut reset_rng);
    let mut resets = vec![(0, task.qpos().to_vec(), task.qvel().to_vec())];
    for t in 0..steps {
        let step = task.step(&actions[t * spec.act_dim..(t + 1) * spec.act_dim]).unwrap();
        if step.terminated || step.truncated {
            task.reset(&mut reset_rng);
            resets.push((t + 1, task.qpos().to_vec(), task.qvel().to_vec()));
        }
    }
    Workload { actions, resets }
}

fn time_task(task: &mut dyn Task, w: &Workload, steps: usize) -> f64 {
    let act_dim = task.spec().act_dim;
    let mut next = 0;
    let start = Instant::now();
    for t in 0..steps {
        if next < w.resets.len() && w.resets[next].0 == t {
            task.reset_to(&w.resets[next].1, &w.resets[next].2).unwrap();
            next += 1;
        }
        let step = task.step(&w.actions[t * act_dim..(t + 1) * act_dim]).unwrap();
        std::hint::black_box(step);
    }
    steps as f64 / start.elapsed().as_secs_f64()
}

fn time_raw(data: &mut MjData<Arc<MjModel>>, frame_skip: usize, w: &Workload, steps: usize) -> f64 {
    let nu = data.ctrl().len();
    let mut next = 0;
    let start = Instant::now();
    for t in 0..steps {
        if next < w.resets.len() && w.resets[next].0 == t {
            data.reset();
            data.qpos_mut().copy_from_slice(&w.resets[next].1);
            data.qvel_mut().copy_from_slice(&w.resets[next].2);
            data.forward();
            next += 1;
        }
        data.ctrl_mut().copy_from_slice(&w.actions[t * nu..(t + 1) * nu]);
        for _ in 0..frame_skip {
            data.step();
        }
    }
    std::hint::black_box(data.qpos()[0]);
    steps as f64 / start.elapsed().as_secs_f64()
}

fn min_median(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2])
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let steps: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(4000);
    let reps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(7);
    let names: Vec<String> = if args.len() > 2 {
        args[2..].to_vec()
    } else {
        task_names().into_iter().map(String::from).collect()
    };
    println!(
        "env steps/s, {steps} steps x {reps} reps, min / median; overhead = 1 - task/raw (medians)"
    );
    println!(
        "{:<20} {:>9} {:>19} {:>19} {:>9}",
        "task", "resets", "raw mj_step", "task.step", "overhead"
    );
    for name in names {
        let mut task = make_task(&name).unwrap_or_else(|e| panic!("{e}"));
        let spec = task.spec().clone();
        let model = Arc::new(MjModel::from_xml(assets_dir().join(spec.xml)).unwrap());
        let mut data = MjData::new(model);
        let w = record(task.as_mut(), steps);
        let (mut raw, mut ours) = (Vec::new(), Vec::new());
        time_raw(&mut data, spec.frame_skip, &w, steps.min(500));
        time_task(task.as_mut(), &w, steps.min(500));
        for _ in 0..reps {
            raw.push(time_raw(&mut data, spec.frame_skip, &w, steps));
            ours.push(time_task(task.as_mut(), &w, steps));
        }
        let (raw_min, raw_med) = min_median(raw);
        let (task_min, task_med) = min_median(ours);
        println!(
            "{:<20} {:>9} {:>9.0} / {:>7.0} {:>9.0} / {:>7.0} {:>8.1}%",
            name,
            w.resets.len() - 1,
            raw_min,
            raw_med,
            task_min,
            task_med,
            100.0 * (1.0 - task_med / raw_med)
        );
    }
}
