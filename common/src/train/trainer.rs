//! The single-process trainer: Algorithm 1 as the composition of its roles — the actors,
//! the model-trainer, weight-meta and the learner — in one process, [`Trainer`], and
//! [`train`], its loop with checkpoints. A pipeline runs the same roles in their own processes
//! and moves between them what [`Trainer::iteration`] hands from one to the next, so both
//! runs are one computation.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::actor::Actor;
use super::checkpoint::Checkpoint;
use super::learner::{Deployment, Learner};
use super::metric_streams::write_row;
use super::model_trainer::ModelTrainer;
use super::real_batch::RealBatch;
use super::resources::ResourceLog;
use super::run_dir::{ParamChecksums, RunDir, Summary, checksum_hex};
use super::schedule::Due;
use super::segments::{self, Segment};
use super::weight_meta::WeightMeta;
use crate::algo::imagine::TransitionSets;
use crate::algo::model::FitReport;
use crate::algo::sac::Sac;
use crate::config::Config;

/// How a call to [`train`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The configured number of steps was reached; `summary.json` is written.
    Completed(Box<Summary>),
    /// The stop flag was raised (Ctrl-C); a checkpoint at `env_steps` is written.
    Interrupted {
        /// Env steps at the checkpoint.
        env_steps: u64,
    },
}

/// What the caller asks of [`train`] besides the config.
pub struct TrainOptions<'a> {
    /// The run directory (created for a fresh run, read for a resumed one).
    pub run_dir: &'a Path,
    /// Continue the run in `run_dir` from its latest checkpoint.
    pub resume: bool,
    /// Checked before every env step; when set, the run checkpoints and returns.
    pub stop: &'a AtomicBool,
    /// Called after every env step with the progress so far.
    pub progress: &'a mut dyn FnMut(&Progress),
    /// The running binary's version and commit, recorded in `summary.json`.
    pub build: &'a str,
}

/// What a progress display shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Env steps taken.
    pub env_steps: u64,
    /// Env steps the run is configured for.
    pub total_steps: u64,
    /// Return of the last finished training episode.
    pub last_return: Option<f64>,
    /// Mean return of the last evaluation.
    pub last_eval: Option<f64>,
}

/// A training run of SAC, PE-SAC or ReW-PE-SAC in one process, and its run directory; a
/// [`Checkpoint`] is a copy of its state. A role the algorithm lacks is `None` (SAC has no
/// model-trainer; PE-SAC has no weight-meta).
pub struct Trainer {
    config: Config,
    dir: RunDir,
    /// The actors, in id order.
    actors: Vec<Actor>,
    /// The ensemble and imagination (PE-SAC, ReW-PE-SAC).
    model_trainer: Option<ModelTrainer>,
    /// The weight network's meta step (ReW-PE-SAC with `reweight.learn`).
    weight_meta: Option<WeightMeta>,
    learner: Learner,
    /// `metrics/resources.jsonl`: the run's cost at every checkpoint.
    resources: ResourceLog,
    /// The iteration's real rows, then its training rollouts (buffers reused).
    real: RealBatch,
    train_sets: TransitionSets,
}

/// Trains `config` (SAC, PE-SAC or ReW-PE-SAC), writing the run directory, which it holds
/// ([`RunDir::lock`]) until it returns; resumes from its latest checkpoint if asked.
pub fn train(config: &Config, options: TrainOptions<'_>) -> anyhow::Result<Outcome> {
    let _lock = RunDir::at(options.run_dir).lock()?;
    let total = config.run.steps;
    let mut trainer = if options.resume {
        let trainer = Trainer::resume(config, options.run_dir)?;
        if total < trainer.env_steps() {
            anyhow::bail!(
                "run.steps = {total} is less than the {} env steps the run in {} has taken; give at least that many",
                trainer.env_steps(),
                options.run_dir.display()
            );
        }
        trainer.dir.record_steps(total)?;
        trainer
    } else {
        Trainer::new(config, options.run_dir)?
    };
    segments::append(&trainer.dir, &Segment::here(trainer.env_steps(), options.build))?;
    while trainer.env_steps() < total {
        if options.stop.load(Ordering::Relaxed) {
            trainer.checkpoint()?;
            return Ok(Outcome::Interrupted { env_steps: trainer.env_steps() });
        }
        trainer.iteration()?;
        (options.progress)(&Progress {
            env_steps: trainer.env_steps(),
            total_steps: total,
            last_return: trainer.learner.last_return(),
            last_eval: trainer.learner.last_eval_mean(),
        });
    }
    let mut summary = trainer.summary(options.build);
    summary.gemm_kernels = segments::kernels(&segments::read(&trainer.dir)?);
    trainer.dir.write_summary(&summary)?;
    Ok(Outcome::Completed(Box::new(summary)))
}

impl Trainer {
    /// A fresh run of `config` in the new run directory `root`.
    ///
    /// # Errors
    /// If the directory cannot be made or the task cannot be built.
    pub fn new(config: &Config, root: &Path) -> anyhow::Result<Self> {
        let dir = RunDir::create(root, config)?;
        let actors = (0..config.pipeline.actors)
            .map(|id| Actor::new(config, id))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let (obs, act) = (actors[0].spec().obs_dim, actors[0].spec().act_dim);
        let model_trainer = match config.run.algo.is_model_based() {
            true => Some(ModelTrainer::new(config)?),
            false => None,
        };
        let weight_meta =
            (super::schedule::learns_weights(config)).then(|| WeightMeta::new(config, obs, act));
        // Before the learner opens the event file, which replays it.
        let resources = ResourceLog::open(&dir.metrics_path("resources"), 0)?;
        let learner = Learner::new(config, root, Deployment::SingleProcess)?;
        Ok(Self::assemble(config, dir, actors, model_trainer, weight_meta, learner, resources))
    }

    /// The run in `root`, continued from its latest checkpoint.
    ///
    /// # Errors
    /// If the checkpoint cannot be read or does not match `config`.
    pub fn resume(config: &Config, root: &Path) -> anyhow::Result<Self> {
        let dir = RunDir::at(root);
        let (learner, actors, model) = Checkpoint::load(&dir.latest_checkpoint())?.into_roles();
        learner.check_run(config, root)?;
        if actors.len() != config.pipeline.actors {
            anyhow::bail!(
                "the checkpoint in {} has {} actors, but the config asks for pipeline.actors = {}",
                root.display(),
                actors.len(),
                config.pipeline.actors
            );
        }
        let resources = ResourceLog::open(&dir.metrics_path("resources"), learner.env_steps)?;
        let reweight = learner.reweight.clone();
        let learner = Learner::restore(config, root, learner, Deployment::SingleProcess)?;
        let actors = (actors.iter().enumerate())
            .map(|(id, state)| Actor::restore(config, id, state))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let (obs, act) = (actors[0].spec().obs_dim, actors[0].spec().act_dim);
        let weight_meta = match reweight {
            Some(state) => Some(WeightMeta::restore(config, obs, act, state)?),
            None => None,
        };
        let model_trainer = match model {
            Some((model, fits)) => Some(ModelTrainer::restore(config, model, fits)?),
            None => None,
        };
        Ok(Self::assemble(config, dir, actors, model_trainer, weight_meta, learner, resources))
    }

    fn assemble(
        config: &Config,
        dir: RunDir,
        actors: Vec<Actor>,
        model_trainer: Option<ModelTrainer>,
        weight_meta: Option<WeightMeta>,
        learner: Learner,
        mut resources: ResourceLog,
    ) -> Self {
        resources.mirror_to(learner.events());
        let (obs, act) = (actors[0].spec().obs_dim, actors[0].spec().act_dim);
        Self {
            config: config.clone(),
            dir,
            actors,
            model_trainer,
            weight_meta,
            learner,
            resources,
            real: RealBatch::new(obs, act),
            train_sets: TransitionSets::default(),
        }
    }

    /// Env steps taken.
    pub fn env_steps(&self) -> u64 {
        self.learner.env_steps()
    }

    /// The SAC learner (critics, policy, temperature).
    pub fn sac(&self) -> &Sac<f32> {
        self.learner.sac()
    }

    /// One iteration of Algorithm 1 — each role's step, handed what the previous one made,
    /// as the pipeline's processes hand it on — then its metrics rows, evaluation and
    /// checkpoint when due. Learning starts after `sac.random_steps` env steps. Returns the
    /// ensemble fit's report when one ran.
    ///
    /// # Errors
    /// From the task, the replay buffer, the weight network's input or the run directory.
    pub fn iteration(&mut self) -> anyhow::Result<Option<FitReport>> {
        // Algorithm 1: "interact with the environment", every actor in id order.
        let iteration = self.env_steps() / self.config.pipeline.steps_per_iteration();
        self.real.clear();
        let (sac, _) = self.learner.shared();
        for actor in &mut self.actors {
            actor.interact(sac, &self.config, iteration, &mut self.real)?;
        }
        self.learner.take_real(&self.real)?;
        let due = Due::of(&self.config, iteration);
        let mut fit = None;
        if due.learning {
            fit = self.imagine(&due)?;
            self.learner.update()?;
        }
        if self.learner.end_iteration()? {
            self.checkpoint()?;
        }
        Ok(fit)
    }

    /// The model-trainer's and weight-meta's steps of a learning iteration, and the
    /// learner's intake of what they made (PE-SAC, ReW-PE-SAC).
    fn imagine(&mut self, due: &Due) -> anyhow::Result<Option<FitReport>> {
        let Some(model_trainer) = self.model_trainer.as_mut() else { return Ok(None) };
        let (sac, replay) = self.learner.shared();
        let train = &mut self.train_sets;
        // A single process's fit is never given up half-way: a stop waits for the iteration.
        let never = AtomicBool::new(false);
        let imagined = model_trainer.imagine(due, replay, sac, train, &never)?;
        let imagined = imagined.ok_or_else(|| anyhow::anyhow!("a model fit was stopped"))?;
        let mut meta = None;
        if let Some(weight_meta) = self.weight_meta.as_mut() {
            if let Some(meta_sets) = imagined.meta {
                meta = weight_meta.meta_step(due, replay, sac, meta_sets)?;
                self.learner.take_weights(weight_meta.state());
            }
            weight_meta.observe(&self.train_sets);
        }
        if let Some(row) = imagined.model_row(due.env_steps) {
            self.resources.add_fit(row.report.wall_s);
            write_row(&mut self.learner.streams_mut().model, &row)?;
        }
        self.learner.take_train_sets(&mut self.train_sets, meta)?;
        if let Some(probes) = imagined.probes {
            self.learner.take_probes(probes)?;
        }
        Ok(imagined.fit)
    }

    /// Writes a checkpoint (and a policy snapshot) of the run as it stands.
    ///
    /// # Errors
    /// If a metrics stream cannot be flushed or a file cannot be written.
    pub fn checkpoint(&mut self) -> anyhow::Result<()> {
        let learner = self.learner.checkpoint()?;
        let model = self.model_trainer.as_ref().map(ModelTrainer::state);
        let reweight = self.weight_meta.as_ref().map(|w| w.state().clone());
        let actors = self.actors.iter().map(Actor::state).collect();
        let ck = Checkpoint::compose(learner, actors, model, reweight);
        let (path, started) = (self.dir.latest_checkpoint(), Instant::now());
        ck.save(&path)?;
        let saved = (started.elapsed().as_secs_f64(), std::fs::metadata(&path)?.len());
        let (step, wall, replay) = (ck.env_steps, ck.wall_s, ck.replay.len());
        self.resources.row(step, wall, replay, saved)?;
        Ok(())
    }

    /// Checksums of the parameters as they stand.
    pub fn checksums(&self) -> ParamChecksums {
        let mut sums = self.learner.checksums();
        sums.ensemble = self.model_trainer.as_ref().map(|m| checksum_hex(m.model_params()));
        sums
    }

    /// The run's `summary.json` as it stands.
    pub fn summary(&self, build: &str) -> Summary {
        let mut summary = self.learner.summary(build);
        summary.checksums = self.checksums();
        summary
    }
}
