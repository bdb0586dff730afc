//! A saved task state continues the episode bit for bit in a fresh task (what checkpoints and
//! resume rely on), for tasks whose rewards read quantities of the previous physics step.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rewsac_common::env::{EnvError, Task, make_task};

/// Observations, rewards and flags of `actions` applied in turn, as bits.
fn trace(task: &mut dyn Task, actions: &[Vec<f64>]) -> Vec<u64> {
    let mut out = Vec::new();
    for a in actions {
        let step = task.step(a).unwrap();
        out.extend(task.observation().iter().map(|x| x.to_bits()));
        out.push(step.reward.to_bits());
        out.push(u64::from(step.terminated) << 1 | u64::from(step.truncated));
    }
    out
}

fn actions(task: &dyn Task, n: usize, rng: &mut StdRng) -> Vec<Vec<f64>> {
    let spec = task.spec();
    (0..n)
        .map(|_| {
            (0..spec.act_dim)
                .map(|i| rng.random_range(spec.action_low[i]..spec.action_high[i]))
                .collect()
        })
        .collect()
}

#[test]
fn a_restored_state_continues_the_episode_bit_exactly() {
    for name in ["Hopper-v5", "Ant-v5", "HalfCheetah", "Humanoid-v5", "InvertedPendulum-v5"] {
        let mut rng = StdRng::seed_from_u64(1);
        let mut task = make_task(name).unwrap();
        task.reset(&mut rng);
        let warmup = actions(task.as_ref(), 40, &mut rng);
        trace(task.as_mut(), &warmup);
        let saved = task.save_state();
        let rest = actions(task.as_ref(), 30, &mut rng);
        let expected = trace(task.as_mut(), &rest);

        let mut fresh = make_task(name).unwrap();
        fresh.reset(&mut StdRng::seed_from_u64(99));
        fresh.restore_state(&saved).unwrap();
        assert_eq!(fresh.elapsed_steps(), 40, "{name}: the step count is restored");
        assert_eq!(fresh.save_state(), saved, "{name}: saving right after restoring is a no-op");
        assert_eq!(trace(fresh.as_mut(), &rest), expected, "{name}: the continuation differs");
    }
}

#[test]
fn a_state_restores_only_into_its_own_task() {
    let hopper = make_task("Hopper-v5").unwrap();
    let mut walker = make_task("Walker2d-v5").unwrap();
    let err = walker.restore_state(&hopper.save_state()).unwrap_err();
    assert!(matches!(err, EnvError::StateMismatch { .. }), "{err:?}");
    assert!(err.to_string().contains("Hopper-v5"), "{err}");
    let mut bad = hopper.save_state();
    bad.physics[3] = f64::NAN;
    let mut other = make_task("Hopper-v5").unwrap();
    assert!(other.restore_state(&bad).is_err(), "a NaN state is refused");
}
