//! Bad input to tasks: a clear error or documented behaviour, never a panic inside MuJoCo.

use rewsac_common::env::{EnvError, make_task, task_names};

#[test]
fn wrong_action_length_is_an_error_that_names_both_lengths() {
    let mut t = make_task("Hopper").unwrap();
    let err = t.step(&[0.0; 4]).unwrap_err();
    assert!(matches!(err, EnvError::ActionLength { expected: 3, got: 4, .. }), "{err:?}");
    assert_eq!(err.to_string(), "task Hopper: action has 4 components, expected 3");
    assert_eq!(t.elapsed_steps(), 0, "a rejected action does not advance the task");
}

#[test]
fn nan_and_infinite_actions_are_rejected_before_they_reach_mujoco() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut t = make_task("Ant-v5").unwrap();
        let qpos = t.qpos().to_vec();
        let mut a = vec![0.0; 8];
        a[5] = bad;
        let err = t.step(&a).unwrap_err();
        assert!(matches!(err, EnvError::NonFiniteAction { index: 5, .. }), "{err:?}");
        assert!(err.to_string().contains("action[5]"), "{err}");
        assert_eq!(t.qpos(), &qpos[..], "the simulation is untouched");
    }
}

#[test]
fn out_of_range_actions_are_clipped_to_ctrlrange() {
    // Documented behaviour: step clips each component to the actuator's ctrlrange, and the
    // reward's control cost is charged on the clipped (applied) action.
    for name in ["Hopper", "Humanoid-v5", "InvertedPendulum-v5"] {
        let mut wild = make_task(name).unwrap();
        let mut bounded = make_task(name).unwrap();
        let spec = wild.spec().clone();
        let huge: Vec<f64> =
            (0..spec.act_dim).map(|i| if i % 2 == 0 { 1e6 } else { -1e6 }).collect();
        let clipped: Vec<f64> = (0..spec.act_dim)
            .map(|i| if i % 2 == 0 { spec.action_high[i] } else { spec.action_low[i] })
            .collect();
        for _ in 0..5 {
            let a = wild.step(&huge).unwrap();
            let b = bounded.step(&clipped).unwrap();
            assert_eq!(a, b, "{name}: same step result");
            assert_eq!(wild.qpos(), bounded.qpos(), "{name}: same physics");
            assert_eq!(wild.observation(), bounded.observation(), "{name}: same observation");
        }
    }
}

#[test]
fn bad_states_are_rejected() {
    let mut t = make_task("HalfCheetah").unwrap();
    let err = t.reset_to(&[0.0; 3], &[0.0; 9]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "task HalfCheetah: qpos must have 9 finite values, got 3 (finite: true)"
    );
    let err = t.reset_to(&[0.0; 9], &[f64::NAN; 9]).unwrap_err();
    assert!(matches!(err, EnvError::BadState { what: "qvel", finite: false, .. }), "{err:?}");
}

#[test]
fn unknown_task_lists_the_valid_names() {
    let err = make_task("Hoper").err().expect("an unknown name must fail");
    let message = err.to_string();
    assert!(message.starts_with("unknown task 'Hoper'; valid tasks: HalfCheetah, "), "{message}");
    for name in task_names() {
        assert!(message.contains(name), "{message} lists {name}");
    }
    assert_eq!(task_names().len(), 13);
}
