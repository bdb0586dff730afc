//! The two random phases of SAC's loop, in any precision: the action of one env step and one
//! update on a fresh real minibatch. The trainer runs them in f32; [`super::trace`] runs the
//! same draws in f64 beside a reference implementation.

use rand::RngExt;

use crate::algo::sac::{Sac, SacBatch, SacStats};
use crate::nn::Scalar;
use crate::replay::{Batch, ReplayBuffer, ReplayError};
use crate::rng::{Role, stream};

/// The action in `[−1, 1]^A` at env step `env_step` of the run seeded `seed`, from the actor's
/// stream of that step: uniform during the first `random_steps` steps, then a sample of
/// `π(·|obs)`.
pub(crate) fn explore<T: Scalar>(
    sac: &mut Sac<T>,
    obs: &[T],
    seed: u64,
    env_step: u64,
    random_steps: u64,
    unit: &mut [T],
) {
    let mut rng = stream(seed, Role::Actor, env_step);
    if env_step < random_steps {
        // f32 draws whatever T is, so an f64 run takes the f32 run's random actions.
        unit.iter_mut().for_each(|u| *u = T::of(f64::from(rng.random_range(-1.0f32..=1.0))));
    } else {
        sac.act(obs, 1, Some(&mut rng), T::one(), unit);
    }
}

/// `to` becomes `from` in precision `T` (exact: every f32 is a T), reusing `to`'s allocation.
pub(crate) fn widen<T: Scalar>(from: &[f32], to: &mut Vec<T>) {
    to.clear();
    to.extend(from.iter().map(|&x| T::of(f64::from(x))));
}

/// A replay minibatch copied into the learner's precision (allocated once, then reused).
#[derive(Debug, Default)]
pub(crate) struct Minibatch<T> {
    obs: Vec<T>,
    actions: Vec<T>,
    rewards: Vec<T>,
    next_obs: Vec<T>,
    terminated: Vec<T>,
}

impl<T: Scalar> Minibatch<T> {
    fn load(&mut self, b: &Batch) -> SacBatch<'_, T> {
        widen(&b.obs, &mut self.obs);
        widen(&b.actions, &mut self.actions);
        widen(&b.rewards, &mut self.rewards);
        widen(&b.next_obs, &mut self.next_obs);
        widen(&b.terminated, &mut self.terminated);
        SacBatch {
            n: b.n,
            obs: &self.obs,
            actions: &self.actions,
            rewards: &self.rewards,
            next_obs: &self.next_obs,
            terminated: &self.terminated,
        }
    }
}

/// One SAC update on `batch_size` transitions drawn uniformly from `replay`: the learner's
/// stream of this update number draws the indices, then the update's noise.
pub(crate) fn real_update<T: Scalar>(
    sac: &mut Sac<T>,
    replay: &ReplayBuffer,
    seed: u64,
    batch_size: usize,
    batch: &mut Batch,
    minibatch: &mut Minibatch<T>,
) -> Result<SacStats, ReplayError> {
    let mut rng = stream(seed, Role::Learner, sac.state.updates);
    replay.sample(batch_size, &mut rng, batch)?;
    Ok(sac.update(&minibatch.load(batch), None, &mut rng))
}
