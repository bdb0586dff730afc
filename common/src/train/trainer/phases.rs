//! The phases of one iteration of Algorithm 1, as [`Trainer`]'s public functions. The
//! single-process loop runs them all in order; a pipeline's learner runs the learner's half
//! ([`Trainer::take_real`], [`Trainer::take_train_sets`], [`Trainer::take_probes`], the
//! updates and [`Trainer::end_iteration`]) on inputs the other processes made with the same
//! role functions, so both runs are one computation.

use super::Trainer;
use crate::algo::imagine::TransitionSets;
use crate::algo::model::FitReport;
use crate::algo::reweight::{MetaStats, ReweightState};
use crate::train::metric_streams::write_row;
use crate::train::real_batch::RealBatch;
use crate::train::sac_step::real_update;
use crate::train::schedule;

impl Trainer {
    /// One iteration of Algorithm 1, then its metrics rows, evaluation and checkpoint when
    /// they are due. Learning starts after `sac.random_steps` env steps.
    ///
    /// # Errors
    /// From the task, the replay buffer, the weight network's input or the run directory.
    pub fn iteration(&mut self) -> anyhow::Result<()> {
        self.interact()?;
        if self.learning() {
            self.fit_model()?;
            self.imagine_meta()?;
            self.meta_step()?;
            self.imagine_train()?;
            self.imaginary_updates()?;
            self.real_updates()?;
        }
        self.end_iteration()
    }

    /// Whether the iteration just taken learns: `sac.random_steps` env steps are done.
    pub fn learning(&self) -> bool {
        schedule::learning(&self.config, self.env_steps)
    }

    /// Every actor's `pipeline.steps_per_actor` env steps, in id order: uniform random
    /// actions during `sac.random_steps`, then the policy's samples; then
    /// [`Trainer::take_real`] of the iteration's rows.
    ///
    /// # Errors
    /// From a task's step or the replay buffer.
    pub fn interact(&mut self) -> anyhow::Result<()> {
        let mut real = std::mem::take(&mut self.buffers.real);
        real.clear();
        let steps = self.config.pipeline.steps_per_actor;
        for (a, actor) in self.actors.iter_mut().enumerate() {
            let first = self.env_steps + a as u64 * steps;
            actor.collect(&mut self.sac, &self.config, first, steps, &mut real)?;
        }
        let taken = self.take_real(&real);
        self.buffers.real = real;
        taken
    }

    /// The learner's intake of an iteration's real rows (every actor's
    /// `pipeline.steps_per_actor`, in id order): finished episodes are logged, the rows go to
    /// the replay buffer, and the env steps advance by the iteration's.
    ///
    /// # Errors
    /// If the batch is not one iteration's, or the replay buffer refuses a row.
    pub fn take_real(&mut self, real: &RealBatch) -> anyhow::Result<()> {
        let steps = self.config.pipeline.steps_per_actor;
        if real.len() as u64 != self.steps_per_iteration() {
            anyhow::bail!(
                "an iteration has {} real transitions ({} actors × {steps}), got {}",
                self.steps_per_iteration(),
                self.config.pipeline.actors,
                real.len()
            );
        }
        let mut ends = std::mem::take(&mut self.buffers.ends);
        ends.clear();
        for a in 0..self.config.pipeline.actors {
            let first = self.env_steps + a as u64 * steps;
            let rows = a * steps as usize..(a + 1) * steps as usize;
            self.episodes_in_flight.follow(a, first, real, rows, &mut ends);
        }
        real.push_into(&mut self.replay)?;
        self.env_steps += self.steps_per_iteration();
        let logged = ends.iter().try_for_each(|&end| self.end_episode(end));
        self.buffers.ends = ends;
        logged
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
        let due = schedule::fit_due(&self.config, self.env_steps);
        let Some(mb) = self.model_based.as_mut() else { return Ok(None) };
        if !due {
            return Ok(None);
        }
        let report = mb.refit(&self.config, &self.replay);
        if let Some(log) = &mut self.resources {
            log.add_fit(report.wall_s);
        }
        write_row(&mut self.streams.model, &mb.row(self.env_steps, &report))?;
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

    /// Whether a meta step is due in the iteration just taken (ReW-PE-SAC learns weights).
    pub fn meta_due(&self) -> bool {
        schedule::meta_due(&self.config, self.env_steps)
    }

    /// PE-SAC, ReW-PE-SAC: `N_t` explore rollouts per env step into the imaginary pool
    /// ([`Trainer::take_train_sets`]), then the probes when due ([`Trainer::take_probes`]).
    ///
    /// # Errors
    /// From the replay buffer, the weight network's input or the metrics streams.
    pub fn imagine_train(&mut self) -> anyhow::Result<()> {
        let Some(mb) = self.model_based.as_mut() else { return Ok(()) };
        let (config, step, task) = (&self.config, self.env_steps, self.eval_task.as_ref());
        mb.imagine(config, step, task, &self.replay, &mut self.sac)?;
        let meta = self.meta.take();
        self.take_train_sets(meta)?;
        let Some(mb) = self.model_based.as_mut() else { return Ok(()) };
        let (config, step, task) = (&self.config, self.env_steps, self.eval_task.as_ref());
        let row = mb.probe(config, step, task, &self.replay, &mut self.sac)?;
        if let Some(row) = row {
            write_row(&mut self.streams.probes, &row)?;
        }
        Ok(())
    }

    /// The buffer the next training rollouts go to (a pipeline's learner decodes the
    /// `imagined/train` frame into it before [`Trainer::take_train_sets`]).
    pub fn train_sets_mut(&mut self) -> Option<&mut TransitionSets> {
        self.model_based.as_mut().map(|mb| &mut mb.sets)
    }

    /// The weight network's state (a pipeline's learner replaces it with weight-meta's
    /// snapshot when a meta step ran).
    pub fn reweight_state_mut(&mut self) -> Option<&mut ReweightState> {
        Some(&mut self.model_based.as_mut()?.reweighter.as_mut()?.state)
    }

    /// The learner's intake of the iteration's training rollouts (from
    /// [`Trainer::train_sets_mut`]): into the pool, weighed by the newest `θ_w`, and
    /// ReW-PE-SAC's weights row with the iteration's meta step `meta`.
    ///
    /// # Errors
    /// If the sets are malformed or the row cannot be written.
    pub fn take_train_sets(&mut self, meta: Option<MetaStats>) -> anyhow::Result<()> {
        let Some(mb) = self.model_based.as_mut() else { return Ok(()) };
        mb.add_train_sets()?;
        if let Some(row) = mb.weights_row(self.env_steps, meta) {
            write_row(&mut self.streams.weights, &row)?;
        }
        Ok(())
    }

    /// Whether probes are due in the iteration just taken (ReW-PE-SAC learns weights and
    /// `reweight.probe_temperatures` are set).
    pub fn probes_due(&self) -> bool {
        schedule::probes_due(&self.config, self.env_steps)
    }

    /// A pipeline learner's intake of the probes imagined by the model-trainer, one set
    /// collection per `reweight.probe_temperatures`: their median weights as a probes row.
    ///
    /// # Errors
    /// If the sets are malformed or the row cannot be written.
    pub fn take_probes(&mut self, probes: &[TransitionSets]) -> anyhow::Result<()> {
        let Some(mb) = self.model_based.as_mut() else { return Ok(()) };
        if let Some(row) = mb.score_probes(&self.config, self.env_steps, probes)? {
            write_row(&mut self.streams.probes, &row)?;
        }
        Ok(())
    }

    /// PE-SAC, ReW-PE-SAC: the `K = imagine.updates_per_step` SAC updates per env step on
    /// imaginary minibatches, each transition weighted by its set.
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

    /// The SAC updates on real minibatches, per env step: `sac.updates_per_step` for SAC,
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

    /// The end of an iteration: the train row, evaluation and checkpoint, when due.
    ///
    /// # Errors
    /// From the evaluation's task or the run directory.
    pub fn end_iteration(&mut self) -> anyhow::Result<()> {
        let (total, log) = (self.config.run.steps, &self.config.log);
        let spi = self.steps_per_iteration();
        let at =
            |every| schedule::crossed(self.env_steps, spi, 0, every) || self.env_steps >= total;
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
}
