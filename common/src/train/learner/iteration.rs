//! The learner's half of one iteration of Algorithm 1, in the order both the single process
//! and the learner process call it: [`Learner::take_real`]; after a meta step the weights
//! ([`Learner::take_weights`], or a snapshot decoded into [`Learner::weights_mut`]);
//! [`Learner::take_train_sets`], [`Learner::take_probes`], [`Learner::update`],
//! [`Learner::end_iteration`].

use super::Learner;
use crate::algo::imagine::TransitionSets;
use crate::algo::reweight::{MetaStats, ReweightState};
use crate::train::metric_streams::write_row;
use crate::train::real_batch::RealBatch;
use crate::train::sac_step::real_update;
use crate::train::schedule;

impl Learner {
    /// The iteration's real rows (every actor's `pipeline.steps_per_actor`, in id order;
    /// Algorithm 1: "add to D_env"): finished episodes are logged, the rows go to the replay
    /// buffer, and the env steps advance by the iteration's.
    ///
    /// # Errors
    /// If the batch is not one iteration's, or the replay buffer refuses a row.
    pub fn take_real(&mut self, real: &RealBatch) -> anyhow::Result<()> {
        let (actors, steps) = (self.config.pipeline.actors, self.config.pipeline.steps_per_actor);
        let per_iteration = self.config.pipeline.steps_per_iteration();
        if real.len() as u64 != per_iteration {
            anyhow::bail!(
                "an iteration has {per_iteration} real transitions ({actors} actors × {steps}), got {}",
                real.len()
            );
        }
        let mut ends = std::mem::take(&mut self.ends);
        ends.clear();
        for a in 0..actors {
            let first = self.env_steps + a as u64 * steps;
            let rows = a * steps as usize..(a + 1) * steps as usize;
            self.episodes_in_flight.follow(a, first, real, rows, &mut ends);
        }
        real.push_into(&mut self.replay)?;
        self.env_steps += per_iteration;
        let logged = ends.iter().try_for_each(|&end| self.end_episode(end));
        self.ends = ends;
        logged
    }

    /// The weight network after weight-meta's meta step: what a weights snapshot carries
    /// (`θ_w`, the feature statistics, the step and version counts) replaces the replica's.
    pub fn take_weights(&mut self, weights: &ReweightState) {
        if let Some(replica) = self.weights_mut() {
            replica.copy_snapshot_from(weights);
        }
    }

    /// The iteration's training rollouts (PE-SAC, ReW-PE-SAC; Algorithm 1: "add to
    /// D_model"), taken out of `train`, which gets back the buffers of the iteration the
    /// pool dropped: into the pool, weighed with the newest `θ_w` after their features join
    /// the replica's statistics; then ReW-PE-SAC's weights row with the iteration's meta step
    /// `meta`.
    ///
    /// # Errors
    /// If the sets are malformed or the row cannot be written.
    pub fn take_train_sets(
        &mut self,
        train: &mut TransitionSets,
        meta: Option<MetaStats>,
    ) -> anyhow::Result<()> {
        let Some(imaginary) = self.imaginary.as_mut() else { return Ok(()) };
        let sets = std::mem::take(train);
        if let Some(dropped) = imaginary.add(sets, self.reweighter.as_mut())? {
            *train = dropped;
        }
        if self.reweighter.is_some()
            && let Some(row) = imaginary.weights_row(self.env_steps, meta)
        {
            write_row(&mut self.streams.weights, &row)?;
        }
        Ok(())
    }

    /// The probes the model-trainer imagined, one collection per
    /// `reweight.probe_temperatures`: their median weights as a `probes` row.
    ///
    /// # Errors
    /// If the sets are malformed or the row cannot be written.
    pub fn take_probes(&mut self, probes: &[TransitionSets]) -> anyhow::Result<()> {
        let (Some(imaginary), Some(reweighter)) =
            (self.imaginary.as_mut(), self.reweighter.as_mut())
        else {
            return Ok(());
        };
        let row = imaginary.probe_row(&self.config, self.env_steps, probes, reweighter)?;
        write_row(&mut self.streams.probes, &row)?;
        Ok(())
    }

    /// The iteration's SAC updates, per env step (Algorithm 1's policy-optimisation block):
    /// first `K = imagine.updates_per_step` on imaginary minibatches, each transition
    /// weighted by its set (PE-SAC, ReW-PE-SAC), then the real ones —
    /// `imagine.real_updates_per_step` for the model-based algorithms, `sac.updates_per_step`
    /// for SAC.
    ///
    /// # Errors
    /// If the replay buffer is empty or a drawn set's rollout is malformed.
    pub fn update(&mut self) -> anyhow::Result<()> {
        let config = &self.config;
        let per_iteration = config.pipeline.steps_per_iteration();
        if let Some(imaginary) = self.imaginary.as_mut() {
            for _ in 0..config.imagine.updates_per_step as u64 * per_iteration {
                if let Some(stats) =
                    imaginary.update(config, &mut self.sac, self.reweighter.as_mut())?
                {
                    self.interval.add_update(&stats);
                }
            }
        }
        let per_step = match self.imaginary {
            None => config.sac.updates_per_step,
            Some(_) => config.imagine.real_updates_per_step,
        };
        let (seed, n) = (config.run.seed, config.sac.batch_size);
        for _ in 0..per_step as u64 * per_iteration {
            let stats = real_update(
                &mut self.sac,
                &self.replay,
                seed,
                n,
                &mut self.batch,
                &mut self.minibatch,
            )?;
            self.interval.add_update(&stats);
            self.episodes_in_flight.add_real_critic(stats.critic_loss);
        }
        Ok(())
    }

    /// The end of an iteration: the train row and the evaluation when due; returns whether a
    /// checkpoint is (every `checkpoint.every` env steps, and at the run's last step).
    ///
    /// # Errors
    /// From the evaluation's task or a metrics stream.
    pub fn end_iteration(&mut self) -> anyhow::Result<bool> {
        let (total, spi) = (self.config.run.steps, self.config.pipeline.steps_per_iteration());
        let at =
            |every| schedule::crossed(self.env_steps, spi, 0, every) || self.env_steps >= total;
        let c = &self.config;
        let (log_now, eval_now) = (at(c.log.train_every), at(c.eval.every));
        let checkpoint_now = at(c.checkpoint.every);
        if log_now {
            self.log_train_row()?;
        }
        if eval_now {
            self.evaluate()?;
        }
        Ok(checkpoint_now)
    }
}
