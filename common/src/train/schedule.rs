//! When the periodic phases of Algorithm 1 fall due. An iteration takes
//! `pipeline.steps_per_iteration()` env steps, so a period counted in env steps is due in the
//! iteration that reaches one of its multiples; every process of the pipeline asks the same.

use crate::config::{Algo, Config};

/// What falls due in one iteration of a run: the schedule of Algorithm 1 as every role asks
/// it, so the single process and each process of a pipeline agree by construction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Due {
    /// The iteration, from 0.
    pub iteration: u64,
    /// Env steps taken by its end.
    pub env_steps: u64,
    /// It learns: the random steps are done (Algorithm 1's loop body runs).
    pub learning: bool,
    /// The ensemble is refitted on all real data (every `model.train_every` env steps).
    pub fit: bool,
    /// The weight network takes a meta step (every `reweight.meta_every` env steps).
    pub meta: bool,
    /// The probe rollouts are imagined and weighed (every `reweight.probe_every`).
    pub probes: bool,
    /// The iteration whose networks a process other than the learner starts it with.
    pub policy_of: Option<u64>,
}

impl Due {
    /// The schedule of iteration `iteration` of `config`'s run.
    pub fn of(config: &Config, iteration: u64) -> Self {
        let env_steps = (iteration + 1) * config.pipeline.steps_per_iteration();
        let learning = learning(config, env_steps);
        Self {
            iteration,
            env_steps,
            learning,
            fit: learning && fit_due(config, env_steps),
            meta: learning && meta_due(config, env_steps),
            probes: learning && probes_due(config, env_steps),
            policy_of: policy_of(config, iteration),
        }
    }
}

/// Iterations of a run: enough to take `run.steps` env steps.
pub fn iterations(config: &Config) -> u64 {
    config.run.steps.div_ceil(config.pipeline.steps_per_iteration())
}

/// The iteration whose policy snapshot a process takes at the start of iteration `t`: the
/// learner publishes its networks after every iteration that learned, so `t − 1` when that
/// one learned, and none before.
pub fn policy_of(config: &Config, t: u64) -> Option<u64> {
    let previous = t.checked_sub(1)?;
    learning(config, t * config.pipeline.steps_per_iteration()).then_some(previous)
}

/// Whether the iteration that ended at `env_steps` learns: the random steps are done.
pub fn learning(config: &Config, env_steps: u64) -> bool {
    env_steps >= config.sac.random_steps
}

/// Whether `period` env steps after the random ones came round in the iteration that ended
/// at `env_steps`.
fn since_random(config: &Config, env_steps: u64, period: u64) -> bool {
    let spi = config.pipeline.steps_per_iteration();
    crossed(env_steps, spi, config.sac.random_steps, period)
}

/// Whether the ensemble is refitted in that iteration (PE-SAC, ReW-PE-SAC).
pub fn fit_due(config: &Config, env_steps: u64) -> bool {
    config.run.algo.is_model_based() && since_random(config, env_steps, config.model.train_every)
}

/// Refits of the ensemble in the iterations up to `env_steps` (PE-SAC, ReW-PE-SAC): every
/// multiple of `model.train_every` after the random steps, zero included, falls in one.
pub fn fits_by(config: &Config, env_steps: u64) -> u64 {
    match env_steps.checked_sub(config.sac.random_steps) {
        Some(since) if config.run.algo.is_model_based() => {
            since / config.model.train_every.max(1) + 1
        }
        _ => 0,
    }
}

/// Whether the run learns weights: ReW-PE-SAC with `reweight.learn`.
pub fn learns_weights(config: &Config) -> bool {
    config.run.algo == Algo::RewPeSac && config.reweight.learn
}

/// Whether the weight network takes a meta step in that iteration.
pub fn meta_due(config: &Config, env_steps: u64) -> bool {
    learns_weights(config) && since_random(config, env_steps, config.reweight.meta_every)
}

/// Whether the weights of probe sets are measured in that iteration: at every multiple of
/// `reweight.probe_every` env steps, when there are probe temperatures.
pub fn probes_due(config: &Config, env_steps: u64) -> bool {
    let r = &config.reweight;
    learns_weights(config)
        && !r.probe_temperatures.is_empty()
        && env_steps.is_multiple_of(r.probe_every)
}

/// Whether `env_steps − offset` reached a multiple of `period` (zero included) in the
/// iteration of `steps_per_iteration` env steps that ended at `env_steps`: some `m·period`
/// in `(before, after]`. False while `env_steps − offset` is negative.
pub fn crossed(env_steps: u64, steps_per_iteration: u64, offset: u64, period: u64) -> bool {
    let after = i128::from(env_steps) - i128::from(offset);
    let before = after - i128::from(steps_per_iteration);
    let period = i128::from(period.max(1));
    after >= 0 && after.div_euclid(period) > before.div_euclid(period)
}

#[cfg(test)]
mod tests {
    use super::{Due, crossed, fit_due, meta_due, policy_of};
    use crate::config::{Overrides, Preset, resolve};

    #[test]
    fn a_process_takes_the_policy_of_the_iteration_before_once_the_learner_learned_in_it() {
        let mut config = resolve(Preset::Smoke, &Overrides::default()).unwrap();
        config.sac.random_steps = 10;
        config.pipeline.actors = 2;
        config.pipeline.steps_per_actor = 1;
        // Iterations of 2 env steps: iteration 4 ends at 10, the first that learns.
        let taken: Vec<(u64, Option<u64>)> = (0..7).map(|t| (t, policy_of(&config, t))).collect();
        let expected = [(0, None), (1, None), (2, None), (3, None), (4, None), (5, Some(4))];
        assert_eq!(&taken[..6], &expected);
        assert_eq!(taken[6], (6, Some(5)));
        config.sac.random_steps = 0;
        assert_eq!((policy_of(&config, 0), policy_of(&config, 1)), (None, Some(0)));
    }

    #[test]
    fn an_iterations_schedule_is_the_one_of_the_env_steps_it_ends_at() {
        let mut config = resolve(Preset::Smoke, &Overrides::default()).unwrap();
        config.run.algo = crate::config::Algo::RewPeSac;
        (config.sac.random_steps, config.pipeline.actors, config.pipeline.steps_per_actor) =
            (10, 2, 3);
        (config.model.train_every, config.reweight.meta_every) = (12, 6);
        let due: Vec<Due> = (0..12).map(|t| Due::of(&config, t)).collect();
        for d in &due {
            assert_eq!(d.env_steps, (d.iteration + 1) * 6);
            assert_eq!(d.learning, d.env_steps >= 10);
            assert_eq!(d.fit, d.learning && fit_due(&config, d.env_steps));
            assert_eq!(d.meta, d.learning && meta_due(&config, d.env_steps));
        }
        // Learning from iteration 1 (12 env steps); fits where 10 + 12m falls in the iteration.
        let fits: Vec<u64> = due.iter().filter(|d| d.fit).map(|d| d.iteration).collect();
        assert_eq!(fits, [1, 3, 5, 7, 9, 11]);
        assert_eq!((due[1].policy_of, due[2].policy_of), (None, Some(1)));
    }

    #[test]
    fn one_step_iterations_fire_on_the_multiples() {
        let due: Vec<u64> = (1..=20).filter(|&s| crossed(s, 1, 5, 4)).collect();
        assert_eq!(due, [5, 9, 13, 17]);
    }

    #[test]
    fn longer_iterations_fire_once_per_multiple_they_pass() {
        // Iterations of 3 steps end at 3, 6, 9, …: 4 falls in (3, 6], 8 in (6, 9], …
        let due: Vec<u64> = (1..=8).map(|t| 3 * t).filter(|&s| crossed(s, 3, 0, 4)).collect();
        assert_eq!(due, [6, 9, 12, 18, 21, 24]);
        // The first iteration at or past the offset is always due (zero is a multiple).
        assert!(crossed(104, 4, 102, 250) && !crossed(100, 4, 102, 250));
    }
}
