//! The phases of one iteration of Algorithm 1, as [`Trainer`]'s public functions: what the
//! single-process loop runs in order, and what the pipeline's processes will call.

use super::{MODEL, PROBES, Trainer, WEIGHTS};
use crate::algo::model::FitReport;
use crate::algo::reweight::MetaStats;
use crate::train::diagnostics::ProbeRow;
use crate::train::sac_step::real_update;
use crate::train::schedule::crossed;

impl Trainer {
    /// One iteration of Algorithm 1, then its metrics rows, evaluation and checkpoint when
    /// they are due. Learning starts after `sac.random_steps` env steps.
    ///
    /// # Errors
    /// From the task, the replay buffer, the weight network's input or the run directory.
    pub fn iteration(&mut self) -> anyhow::Result<()> {
        self.interact()?;
        if self.env_steps >= self.config.sac.random_steps {
            self.fit_model()?;
            self.imagine_meta()?;
            self.meta_step()?;
            self.imagine_train()?;
            self.imaginary_updates()?;
            self.real_updates()?;
        }
        let (total, log) = (self.config.run.steps, &self.config.log);
        let at = |every: u64| self.crossed(0, every) || self.env_steps == total;
        let (log_now, eval_now, checkpoint_now) =
            (at(log.train_every), at(self.config.eval.every), at(self.config.checkpoint.every));
        if log_now {
            self.log_train_row()?;
        }
        if eval_now {
            self.evaluate()?;
        }
        if checkpoint_now {
            self.checkpoint()?;
        }
        Ok(())
    }

    /// Every actor's `pipeline.steps_per_actor` env steps, in id order: uniform random
    /// actions during `sac.random_steps`, then the policy's samples. The iteration's real
    /// batch goes to the replay buffer, finished episodes are logged.
    ///
    /// # Errors
    /// From a task's step or the replay buffer.
    pub fn interact(&mut self) -> anyhow::Result<()> {
        let b = &mut self.buffers;
        b.real.clear();
        b.ends.clear();
        let steps = self.config.pipeline.steps_per_actor;
        for (a, actor) in self.actors.iter_mut().enumerate() {
            let first = self.env_steps + a as u64 * steps;
            actor.collect(&mut self.sac, &self.config, first, steps, &mut b.real)?;
            let rows = a * steps as usize..(a + 1) * steps as usize;
            self.episodes_in_flight.follow(a, first, &b.real, rows, &mut b.ends);
        }
        b.real.push_into(&mut self.replay)?;
        self.env_steps += self.steps_per_iteration();
        for i in 0..self.buffers.ends.len() {
            self.end_episode(self.buffers.ends[i])?;
        }
        Ok(())
    }

    fn steps_per_iteration(&self) -> u64 {
        self.config.pipeline.steps_per_iteration()
    }

    /// Refits the ensemble on all real data every `model.train_every` env steps after the
    /// random ones (PE-SAC, ReW-PE-SAC); returns the fit's report when one ran.
    ///
    /// # Errors
    /// If the metrics row cannot be written.
    pub fn fit_model(&mut self) -> anyhow::Result<Option<FitReport>> {
        let due = self.every_since_random(self.config.model.train_every);
        let Some(mb) = self.model_based.as_mut() else { return Ok(None) };
        if !due {
            return Ok(None);
        }
        let report = mb.refit(&self.config, &self.replay);
        self.writers[MODEL].write(&mb.row(self.env_steps, &report))?;
        Ok(Some(report))
    }

    /// ReW-PE-SAC with `reweight.learn`: imagines the `N_e` sets of the meta step along real
    /// action sequences, when a meta step is due (every `reweight.meta_every` env steps).
    ///
    /// # Errors
    /// If the replay buffer holds no run of `imagine.horizon` steps yet.
    pub fn imagine_meta(&mut self) -> anyhow::Result<()> {
        if !self.meta_due() {
            return Ok(());
        }
        let Some(mb) = self.model_based.as_mut() else { return Ok(()) };
        mb.imagine_meta(&self.config, self.env_steps, self.eval_task.as_ref(), &self.replay)
    }

    /// ReW-PE-SAC: the meta step of the weight network on the sets of
    /// [`Trainer::imagine_meta`], when one is due.
    ///
    /// # Errors
    /// If the replay buffer is empty or the sets are malformed.
    pub fn meta_step(&mut self) -> anyhow::Result<Option<MetaStats>> {
        if !self.meta_due() {
            return Ok(None);
        }
        let Some(mb) = self.model_based.as_mut() else { return Ok(None) };
        self.meta = mb.meta_step(&self.config, self.env_steps, &self.replay, &self.sac)?;
        Ok(self.meta)
    }

    fn meta_due(&self) -> bool {
        self.every_since_random(self.config.reweight.meta_every)
    }

    /// Whether the env steps after the random ones reached a multiple of `period` (zero
    /// included) in the iteration just taken.
    fn every_since_random(&self, period: u64) -> bool {
        self.crossed(self.config.sac.random_steps, period)
    }

    /// Whether `env_steps − offset` reached a multiple of `period` in the last iteration.
    fn crossed(&self, offset: u64, period: u64) -> bool {
        crossed(self.env_steps, self.steps_per_iteration(), offset, period)
    }

    /// PE-SAC, ReW-PE-SAC: `N_t` explore rollouts into the imaginary pool (reweighted with the
    /// newest `θ_w`); writes ReW-PE-SAC's weights row, and its probes when due.
    ///
    /// # Errors
    /// From the replay buffer, the weight network's input or the metrics streams.
    pub fn imagine_train(&mut self) -> anyhow::Result<()> {
        let Some(mb) = self.model_based.as_mut() else { return Ok(()) };
        let (config, step, task) = (&self.config, self.env_steps, self.eval_task.as_ref());
        mb.imagine(config, step, task, &self.replay, &mut self.sac)?;
        if let Some(row) = mb.weights_row(step, self.meta.take()) {
            self.writers[WEIGHTS].write(&row)?;
        }
        let probe: Option<ProbeRow> = mb.probe(config, step, task, &self.replay, &mut self.sac)?;
        if let Some(row) = probe {
            self.writers[PROBES].write(&row)?;
        }
        Ok(())
    }

    /// PE-SAC, ReW-PE-SAC: the `K = imagine.updates_per_step` SAC updates on imaginary
    /// minibatches, each transition weighted by its set.
    ///
    /// # Errors
    /// If a drawn set's rollout is malformed (the weight network cannot read it).
    pub fn imaginary_updates(&mut self) -> anyhow::Result<()> {
        let updates = self.config.imagine.updates_per_step as u64 * self.steps_per_iteration();
        let Some(mb) = self.model_based.as_mut() else { return Ok(()) };
        for _ in 0..updates {
            if let Some(stats) = mb.update(&self.config, &mut self.sac)? {
                self.interval.add_update(&stats);
            }
        }
        Ok(())
    }

    /// The SAC updates on real minibatches: `sac.updates_per_step` for SAC,
    /// `imagine.real_updates_per_step` for the model-based algorithms.
    ///
    /// # Errors
    /// If the replay buffer is empty.
    pub fn real_updates(&mut self) -> anyhow::Result<()> {
        let config = &self.config;
        let per_step = match self.model_based {
            None => config.sac.updates_per_step,
            Some(_) => config.imagine.real_updates_per_step,
        };
        let updates = per_step as u64 * self.steps_per_iteration();
        let (seed, n) = (config.run.seed, config.sac.batch_size);
        let b = &mut self.buffers;
        for _ in 0..updates {
            let stats =
                real_update(&mut self.sac, &self.replay, seed, n, &mut b.batch, &mut b.minibatch)?;
            self.interval.add_update(&stats);
            self.episodes_in_flight.add_real_critic(stats.critic_loss);
        }
        Ok(())
    }
}
