//! One actor of Algorithm 1's interact phase: its own task instance, stepped with the newest
//! policy. The single-process trainer runs `pipeline.actors` of them in id order; the
//! pipeline runs each in its own process. Both draw from the same streams (docs/design.md §2):
//!
//! - an iteration's transitions are numbered actor by actor, `steps_per_actor` each, and the
//!   action of transition `i` comes from the actor stream `i`;
//! - actor `a`'s `k`-th reset (the first at creation) comes from the reset stream
//!   `k·actors + a`.
//!
//! With one actor both are the env step and the episode number.

use serde::{Deserialize, Serialize};

use super::real_batch::RealBatch;
use super::sac_step::explore;
use crate::algo::sac::Sac;
use crate::config::Config;
use crate::env::{Task, TaskState, make_task};
use crate::replay::Transition;
use crate::rng::{Role, stream};

/// What a checkpoint holds of an actor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorState {
    /// The episode in flight.
    pub task: TaskState,
    /// Resets so far, the first one included.
    pub resets: u64,
}

/// An actor: a task instance and its episode in flight.
pub struct Actor {
    id: usize,
    actors: usize,
    task: Box<dyn Task>,
    resets: u64,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    unit: Vec<f32>,
    action: Vec<f64>,
}

impl Actor {
    /// Actor `id` of `config`'s run, at the start of its first episode.
    ///
    /// # Errors
    /// If the task cannot be built.
    pub fn new(config: &Config, id: usize) -> anyhow::Result<Self> {
        let mut actor = Self::build(config, id, make_task(&config.run.task)?);
        actor.reset(config.run.seed);
        Ok(actor)
    }

    /// Actor `id` of `config`'s run, continuing from `state`.
    ///
    /// # Errors
    /// If the task cannot be built or the state is another task's.
    pub fn restore(config: &Config, id: usize, state: &ActorState) -> anyhow::Result<Self> {
        let mut task = make_task(&config.run.task)?;
        task.restore_state(&state.task)?;
        let mut actor = Self::build(config, id, task);
        actor.resets = state.resets;
        Ok(actor)
    }

    fn build(config: &Config, id: usize, task: Box<dyn Task>) -> Self {
        let (obs, act) = (task.spec().obs_dim, task.spec().act_dim);
        Self {
            id,
            actors: config.pipeline.actors,
            task,
            resets: 0,
            obs: vec![0.0; obs],
            next_obs: vec![0.0; obs],
            unit: vec![0.0; act],
            action: vec![0.0; act],
        }
    }

    /// The actor's state for a checkpoint.
    pub fn state(&self) -> ActorState {
        ActorState { task: self.task.save_state(), resets: self.resets }
    }

    /// The actor's id.
    pub fn id(&self) -> usize {
        self.id
    }

    /// The task's dimensions and limits.
    pub fn spec(&self) -> &crate::env::TaskSpec {
        self.task.spec()
    }

    /// Algorithm 1's "interact with the environment" in iteration `iteration`: the actor's
    /// `pipeline.steps_per_actor` env steps, numbered after those of the iterations before
    /// and of the actors of lower id, appended to `out`.
    ///
    /// # Errors
    /// From the task's step.
    pub fn interact(
        &mut self,
        sac: &mut Sac<f32>,
        config: &Config,
        iteration: u64,
        out: &mut RealBatch,
    ) -> anyhow::Result<()> {
        let steps = config.pipeline.steps_per_actor;
        let first = iteration * config.pipeline.steps_per_iteration() + self.id as u64 * steps;
        self.collect(sac, config, first, steps, out)
    }

    /// Takes `steps` env steps with `sac`'s policy (uniform random actions before
    /// `sac.random_steps`), numbered from `first`; appends the transitions to `out`. A
    /// finished episode is reset at once.
    ///
    /// # Errors
    /// From the task's step.
    pub fn collect(
        &mut self,
        sac: &mut Sac<f32>,
        config: &Config,
        first: u64,
        steps: u64,
        out: &mut RealBatch,
    ) -> anyhow::Result<()> {
        let (seed, random_steps) = (config.run.seed, config.sac.random_steps);
        for index in first..first + steps {
            self.task.observation_f32(&mut self.obs);
            explore(sac, &self.obs, seed, index, random_steps, &mut self.unit);
            self.task.spec().action_from_unit(&self.unit, &mut self.action);
            let step = self.task.step(&self.action)?;
            self.task.observation_f32(&mut self.next_obs);
            let t = Transition {
                obs: &self.obs,
                action: &self.unit,
                reward: step.reward as f32,
                next_obs: &self.next_obs,
                terminated: step.terminated,
                truncated: step.truncated,
            };
            out.push(&t, step.reward);
            if step.terminated || step.truncated {
                self.reset(seed);
            }
        }
        Ok(())
    }

    fn reset(&mut self, seed: u64) {
        let id = self.resets * self.actors as u64 + self.id as u64;
        self.task.reset(&mut stream(seed, Role::Reset, id));
        self.resets += 1;
    }
}
