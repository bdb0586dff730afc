//! The single-process trainer: Algorithm 1 as one type, [`Trainer`], whose phases are public
//! functions (the multi-process pipeline calls the same ones), and [`train`], its loop with
//! logging, evaluation and checkpoints.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::actor::Actor;
use super::checkpoint::Checkpoint;
use super::episodes::{EpisodeEnd, Episodes};
use super::evaluate::{CriticCheck, EvalResult, evaluate};
use super::metric_streams::{MetricStreams, write_row};
use super::model_based::ModelBased;
use super::real_batch::RealBatch;
use super::resources::ResourceLog;
use super::run_dir::{ParamChecksums, RunDir, Summary, checksum_hex};
use super::sac_step::Minibatch;
use super::segments::{self, Segment};
use super::tensorboard;
use crate::algo::reweight::MetaStats;
use crate::algo::sac::{Sac, SacStats};
use crate::config::{Algo, Config};
use crate::env::{Task, TaskSpec, make_task};
use crate::nn::snapshot;
use crate::replay::{Batch, ReplayBuffer};

/// Takes a pipeline learner's checkpoint at the end of an iteration: the iteration and the
/// checkpoint (the learner process writes it as its part of the run's checkpoint when due).
pub type PartSink = Box<dyn FnMut(u64, &Checkpoint) -> anyhow::Result<()>>;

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

/// Sums of the metrics since the last `train.jsonl` row (checkpointed, so rows after a resume
/// are the rows of the uninterrupted run).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct IntervalStats {
    updates: u64,
    critic_loss: f64,
    actor_loss: f64,
    alpha: f64,
    entropy: f64,
    q_mean: f64,
    episodes: u64,
    return_sum: f64,
    length_sum: u64,
    last_return: Option<f64>,
}

impl IntervalStats {
    fn add_update(&mut self, s: &SacStats) {
        self.updates += 1;
        self.critic_loss += s.critic_loss;
        self.actor_loss += s.actor_loss;
        self.alpha += s.alpha;
        self.entropy += s.entropy;
        self.q_mean += s.q_mean;
    }

    fn mean(&self, sum: f64) -> Option<f64> {
        (self.updates > 0).then(|| sum / self.updates as f64)
    }
}

/// One row of `metrics/train.jsonl`.
#[derive(Debug, Serialize)]
struct TrainRow {
    env_step: u64,
    episodes: u64,
    updates: u64,
    replay_size: usize,
    imaginary_pool_size: Option<usize>,
    model_fits: Option<u64>,
    episode_return_mean: Option<f64>,
    episode_length_mean: Option<f64>,
    critic_loss: Option<f64>,
    actor_loss: Option<f64>,
    alpha: Option<f64>,
    entropy: Option<f64>,
    q_mean: Option<f64>,
    updates_per_s: f64,
    env_steps_per_s: f64,
    wall_s: f64,
}

/// One row of `metrics/episodes.jsonl`.
#[derive(Debug, Serialize)]
struct EpisodeRow {
    env_step: u64,
    episode: u64,
    actor: usize,
    #[serde(rename = "return")]
    episode_return: f64,
    length: u64,
    /// Mean `J_Q` of the real updates during the episode (the paper's Figure 5: the critic's
    /// loss on real samples, for every algorithm).
    real_critic_loss: Option<f64>,
}

/// One row of `metrics/eval.jsonl`: the evaluation and the critics' check against it.
#[derive(Debug, Serialize)]
struct EvalRow<'a> {
    #[serde(flatten)]
    result: &'a EvalResult,
    #[serde(flatten)]
    critic: Option<CriticCheck>,
}

mod phases;

/// A training run of SAC, PE-SAC or ReW-PE-SAC in one process, and its run directory; a
/// [`Checkpoint`] is a copy of its state.
///
/// [`Trainer::iteration`] is one iteration of Algorithm 1, made of the phase functions in
/// order: [`interact`](Trainer::interact), [`fit_model`](Trainer::fit_model),
/// [`imagine_meta`](Trainer::imagine_meta), [`meta_step`](Trainer::meta_step),
/// [`imagine_train`](Trainer::imagine_train), [`imaginary_updates`](Trainer::imaginary_updates)
/// and [`real_updates`](Trainer::real_updates). A phase the algorithm lacks does nothing
/// (SAC has no model; PE-SAC has no meta step).
pub struct Trainer {
    config: Config,
    dir: RunDir,
    /// The actors, in id order.
    actors: Vec<Actor>,
    /// Evaluation episodes; also the reward and termination functions of imagination.
    eval_task: Box<dyn Task>,
    sac: Sac<f32>,
    replay: ReplayBuffer,
    /// The ensemble and the imaginary pool (PE-SAC).
    model_based: Option<ModelBased>,
    /// The metrics streams; `None` for a stream another process writes.
    streams: MetricStreams,
    /// `metrics/resources.jsonl` (the single process only: a pipeline's learner neither fits
    /// nor checkpoints the run).
    resources: Option<ResourceLog>,
    /// The learner of a pipeline: its inputs come from other processes, it has no actors
    /// and writes no model rows; its checkpoints go to `part_sink`.
    pipeline_learner: bool,
    /// Where a pipeline's learner puts its checkpoint at the end of an iteration (the
    /// iteration and the checkpoint): the process's own part of the run's checkpoint.
    part_sink: Option<PartSink>,
    env_steps: u64,
    episodes: u64,
    evals: u64,
    /// Every actor's episode in flight.
    episodes_in_flight: Episodes,
    /// The meta step of the iteration in flight, for its weights row.
    meta: Option<MetaStats>,
    interval: IntervalStats,
    last_eval: Option<EvalResult>,
    best_eval_mean: f64,
    wall_before: f64,
    started: Instant,
    /// Timing of the current `train.jsonl` interval (not checkpointed: wall time is not part
    /// of a run's reproducible state).
    interval_started: Instant,
    interval_first_update: u64,
    interval_first_step: u64,
    buffers: StepBuffers,
}

/// Trains `config` (SAC, PE-SAC or ReW-PE-SAC), writing the run directory, which it holds
/// ([`RunDir::lock`]) until it returns; resumes from its latest checkpoint if asked.
pub fn train(config: &Config, options: TrainOptions<'_>) -> anyhow::Result<Outcome> {
    let _lock = RunDir::at(options.run_dir).lock()?;
    let total = config.run.steps;
    let mut trainer = if options.resume {
        let trainer = Trainer::resume(config, options.run_dir)?;
        if total < trainer.env_steps {
            anyhow::bail!(
                "run.steps = {total} is less than the {} env steps the run in {} has taken; give at least that many",
                trainer.env_steps,
                options.run_dir.display()
            );
        }
        trainer.dir.record_steps(total)?;
        trainer
    } else {
        Trainer::new(config, options.run_dir)?
    };
    segments::append(&trainer.dir, &Segment::here(trainer.env_steps, options.build))?;
    while trainer.env_steps < total {
        if options.stop.load(Ordering::Relaxed) {
            trainer.checkpoint()?;
            return Ok(Outcome::Interrupted { env_steps: trainer.env_steps });
        }
        trainer.iteration()?;
        (options.progress)(&Progress {
            env_steps: trainer.env_steps,
            total_steps: total,
            last_return: trainer.interval.last_return,
            last_eval: trainer.last_eval.as_ref().map(|e| e.return_mean),
        });
    }
    let mut summary = trainer.summary(options.build);
    summary.gemm_kernels = segments::kernels(&segments::read(&trainer.dir)?);
    trainer.dir.write_summary(&summary)?;
    Ok(Outcome::Completed(Box::new(summary)))
}

/// The per-iteration buffers of the loop, allocated once.
struct StepBuffers {
    real: RealBatch,
    ends: Vec<EpisodeEnd>,
    batch: Batch,
    minibatch: Minibatch<f32>,
}

impl StepBuffers {
    fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            real: RealBatch::new(obs_dim, act_dim),
            ends: Vec::new(),
            batch: Batch::default(),
            minibatch: Minibatch::default(),
        }
    }
}

impl Trainer {
    /// Env steps taken.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Return of the last finished training episode.
    pub fn last_return(&self) -> Option<f64> {
        self.interval.last_return
    }

    /// The SAC learner (critics, policy, temperature).
    pub fn sac(&self) -> &Sac<f32> {
        &self.sac
    }

    /// The weight network's parameters `θ_w` (ReW-PE-SAC).
    pub fn weight_params(&self) -> Option<&[f32]> {
        let reweighter = self.model_based.as_ref()?.reweighter.as_ref()?;
        Some(&reweighter.state.theta_w)
    }

    /// A fresh run of `config` in the new run directory `root`.
    ///
    /// # Errors
    /// If the directory cannot be made or the task cannot be built.
    pub fn new(config: &Config, root: &Path) -> anyhow::Result<Self> {
        let dir = RunDir::create(root, config)?;
        let actors = (0..config.pipeline.actors)
            .map(|id| Actor::new(config, id))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let (sac, replay) = Self::fresh_learner(config, actors[0].spec())?;
        let streams = MetricStreams::open(&dir, &[], &Self::stream_names(false))?;
        let mut trainer = Self::assemble(config, dir, actors, sac, replay, streams)?;
        trainer.resources = Some(ResourceLog::open(&trainer.dir.metrics_path("resources"), 0)?);
        trainer.open_tensorboard()?;
        Ok(trainer)
    }

    /// The metrics streams this process writes: all of them, but `model` in a pipeline's
    /// learner (the model-trainer writes it).
    fn stream_names(pipeline_learner: bool) -> Vec<&'static str> {
        let names = MetricStreams::NAMES.into_iter();
        names.filter(|&s| !pipeline_learner || s != "model").collect()
    }

    /// A fresh SAC learner (from the learner's stream) and an empty replay buffer for a task
    /// of `spec`'s dimensions.
    fn fresh_learner(config: &Config, spec: &TaskSpec) -> anyhow::Result<(Sac<f32>, ReplayBuffer)> {
        let sac = Sac::initial(spec.obs_dim, spec.act_dim, &config.sac, config.run.seed);
        Ok((sac, ReplayBuffer::new(spec.obs_dim, spec.act_dim, config.replay.capacity)?))
    }

    /// The learner of a pipeline run in `root` (made by the supervisor): the trainer without
    /// its actors, whose real rows, imaginary sets and weights arrive from the other
    /// processes ([`Trainer::take_real`], [`Trainer::take_train_sets`],
    /// [`Trainer::take_probes`]). It writes every metrics stream but `model`.
    ///
    /// # Errors
    /// If a metrics stream cannot be opened.
    pub fn pipeline_learner(config: &Config, root: &Path) -> anyhow::Result<Self> {
        let dir = RunDir::at(root);
        let (sac, replay) = Self::fresh_learner(config, make_task(&config.run.task)?.spec())?;
        let streams = MetricStreams::open(&dir, &[], &Self::stream_names(true))?;
        let mut trainer = Self::assemble(config, dir, Vec::new(), sac, replay, streams)?;
        trainer.pipeline_learner = true;
        trainer.open_tensorboard()?;
        Ok(trainer)
    }

    /// The run in `root`, continued from its latest checkpoint.
    ///
    /// # Errors
    /// If the checkpoint cannot be read or does not match `config`.
    pub fn resume(config: &Config, root: &Path) -> anyhow::Result<Self> {
        let dir = RunDir::at(root);
        let ck = Checkpoint::load(&dir.latest_checkpoint())?;
        Self::from_checkpoint(config, dir, ck, false)
    }

    /// The learner of the pipeline run in `root`, continued from `ck`, its part of the run's
    /// checkpoint.
    ///
    /// # Errors
    /// If `ck` does not match `config`.
    pub fn resume_pipeline_learner(
        config: &Config,
        root: &Path,
        ck: Checkpoint,
    ) -> anyhow::Result<Self> {
        Self::from_checkpoint(config, RunDir::at(root), ck, true)
    }

    /// Makes a pipeline's learner hand each checkpoint to `sink` (with the iteration it ends)
    /// instead of writing the run's `latest.bin`.
    pub fn put_checkpoints_in(&mut self, sink: PartSink) {
        self.part_sink = Some(sink);
    }

    fn from_checkpoint(
        config: &Config,
        dir: RunDir,
        ck: Checkpoint,
        learner: bool,
    ) -> anyhow::Result<Self> {
        let root = dir.root().to_path_buf();
        if ck.task != config.run.task
            || ck.seed != config.run.seed
            || ck.algo != config.run.algo.name()
        {
            anyhow::bail!(
                "the checkpoint in {} is {} on {} with seed {}, but the config asks for {} on {} with seed {}",
                root.display(),
                ck.algo,
                ck.task,
                ck.seed,
                config.run.algo.name(),
                config.run.task,
                config.run.seed
            );
        }
        if !learner && ck.actors.len() != config.pipeline.actors {
            anyhow::bail!(
                "the checkpoint in {} has {} actors, but the config asks for pipeline.actors = {}",
                root.display(),
                ck.actors.len(),
                config.pipeline.actors
            );
        }
        let actors = (ck.actors.iter().enumerate())
            .map(|(id, state)| Actor::restore(config, id, state))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let spec = make_task(&config.run.task)?.spec().clone();
        let nets = crate::algo::sac::SacNets::for_config(spec.obs_dim, spec.act_dim, &config.sac);
        if nets.twin_len() != ck.sac.q.len() || nets.policy.num_params() != ck.sac.policy.len() {
            anyhow::bail!(
                "the checkpoint's networks do not match [sac] hidden = {:?}",
                config.sac.hidden
            );
        }
        let sac = Sac::from_state(nets, ck.sac, &config.sac);
        let streams = MetricStreams::open(&dir, &ck.metrics_bytes, &Self::stream_names(learner))?;
        let mut run = Self::assemble(config, dir, actors, sac, ck.replay, streams)?;
        run.pipeline_learner = learner;
        run.env_steps = ck.env_steps;
        run.episodes = ck.episodes;
        run.evals = ck.evals;
        run.episodes_in_flight = ck.episodes_in_flight;
        run.interval = ck.interval;
        run.last_eval = ck.last_eval;
        run.best_eval_mean = ck.best_eval_mean;
        run.wall_before = ck.wall_s;
        match (run.model_based.as_mut(), ck.model_based) {
            (Some(mb), Some(state)) => mb.restore(config, (spec.obs_dim, spec.act_dim), state)?,
            (None, None) => {}
            _ => anyhow::bail!("the checkpoint's model-based state does not match --algo"),
        }
        run.interval_first_step = ck.env_steps;
        run.interval_first_update = run.sac.state.updates;
        if !learner {
            let path = run.dir.metrics_path("resources");
            run.resources = Some(ResourceLog::open(&path, ck.env_steps)?);
        }
        run.open_tensorboard()?;
        Ok(run)
    }

    fn assemble(
        config: &Config,
        dir: RunDir,
        actors: Vec<Actor>,
        sac: Sac<f32>,
        replay: ReplayBuffer,
        streams: MetricStreams,
    ) -> anyhow::Result<Self> {
        let eval_task = make_task(&config.run.task)?;
        let spec = eval_task.spec();
        let model_based = matches!(config.run.algo, Algo::PeSac | Algo::RewPeSac)
            .then(|| ModelBased::new(config, spec.obs_dim, spec.act_dim));
        let buffers = StepBuffers::new(spec.obs_dim, spec.act_dim);
        Ok(Self {
            config: config.clone(),
            dir,
            episodes_in_flight: Episodes::new(config.pipeline.actors),
            actors,
            eval_task,
            sac,
            replay,
            model_based,
            streams,
            resources: None,
            pipeline_learner: false,
            part_sink: None,
            env_steps: 0,
            episodes: 0,
            evals: 0,
            meta: None,
            interval: IntervalStats::default(),
            last_eval: None,
            best_eval_mean: f64::NEG_INFINITY,
            wall_before: 0.0,
            started: Instant::now(),
            interval_started: Instant::now(),
            interval_first_update: 0,
            interval_first_step: 0,
            buffers,
        })
    }

    /// Opens this process's TensorBoard event file — replaying the streams it writes, as
    /// they stand after [`MetricStreams::open`] cut them back, into a new file in place of
    /// its old ones — and has every stream write its rows to it too.
    fn open_tensorboard(&mut self) -> anyhow::Result<()> {
        let (process, expected) = if self.pipeline_learner {
            tensorboard::PIPELINE_PROCESSES[0]
        } else {
            tensorboard::TRAIN_PROCESS
        };
        let mut names: Vec<&str> = (self.streams.named().into_iter())
            .filter_map(|(name, w)| w.as_ref().map(|_| name))
            .collect();
        if self.resources.is_some() {
            names.push("resources");
        }
        debug_assert_eq!(names, expected, "the streams of {process}");
        let events = tensorboard::EventFile::shared_for_process(&self.dir, process, &names)?;
        for (name, w) in self.streams.named() {
            if let Some(w) = w {
                w.mirror_to(events.clone(), name);
            }
        }
        if let Some(log) = &mut self.resources {
            log.mirror_to(events);
        }
        Ok(())
    }

    fn wall_s(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    fn end_episode(&mut self, end: EpisodeEnd) -> anyhow::Result<()> {
        let row = EpisodeRow {
            env_step: end.env_step,
            episode: self.episodes,
            actor: end.actor,
            episode_return: end.episode_return,
            length: end.length,
            real_critic_loss: end.real_critic_loss,
        };
        write_row(&mut self.streams.episodes, &row)?;
        let i = &mut self.interval;
        i.episodes += 1;
        i.return_sum += end.episode_return;
        i.length_sum += end.length;
        i.last_return = Some(end.episode_return);
        self.episodes += 1;
        Ok(())
    }

    fn log_train_row(&mut self) -> anyhow::Result<()> {
        let secs = self.interval_started.elapsed().as_secs_f64().max(1e-9);
        let i = &self.interval;
        let episodes = (i.episodes > 0).then_some(i.episodes as f64);
        let row = TrainRow {
            env_step: self.env_steps,
            episodes: self.episodes,
            updates: self.sac.state.updates,
            replay_size: self.replay.len(),
            imaginary_pool_size: self.model_based.as_ref().map(|m| m.learner.pool.len()),
            // Counted from the schedule: a pipeline's learner does not fit the ensemble itself.
            model_fits: self.model_based.as_ref().map(|m| {
                let fits = super::schedule::fits_by(&self.config, self.env_steps);
                debug_assert!(self.pipeline_learner || fits == m.imagination.fits());
                fits
            }),
            episode_return_mean: episodes.map(|e| i.return_sum / e),
            episode_length_mean: episodes.map(|e| i.length_sum as f64 / e),
            critic_loss: i.mean(i.critic_loss),
            actor_loss: i.mean(i.actor_loss),
            alpha: i.mean(i.alpha),
            entropy: i.mean(i.entropy),
            q_mean: i.mean(i.q_mean),
            updates_per_s: (self.sac.state.updates - self.interval_first_update) as f64 / secs,
            env_steps_per_s: (self.env_steps - self.interval_first_step) as f64 / secs,
            wall_s: self.wall_s(),
        };
        write_row(&mut self.streams.train, &row)?;
        self.interval =
            IntervalStats { last_return: self.interval.last_return, ..Default::default() };
        self.interval_started = Instant::now();
        self.interval_first_update = self.sac.state.updates;
        self.interval_first_step = self.env_steps;
        Ok(())
    }

    fn evaluate(&mut self) -> anyhow::Result<()> {
        let (seed, episodes) = (self.config.run.seed, self.config.eval.episodes);
        let (result, critic) = evaluate(
            self.eval_task.as_mut(),
            &mut self.sac,
            episodes,
            seed,
            self.evals,
            self.env_steps,
            Some(self.config.sac.gamma),
        )?;
        write_row(&mut self.streams.eval, &EvalRow { result: &result, critic })?;
        self.evals += 1;
        self.best_eval_mean = self.best_eval_mean.max(result.return_mean);
        self.last_eval = Some(result);
        Ok(())
    }

    /// Writes a checkpoint (and a policy snapshot) of the run as it stands.
    ///
    /// # Errors
    /// If a metrics stream cannot be flushed or a file cannot be written.
    pub fn checkpoint(&mut self) -> anyhow::Result<()> {
        let ck = self.checkpoint_state()?;
        self.write_policy_snapshot()?;
        if !self.pipeline_learner {
            let (path, started) = (self.dir.latest_checkpoint(), Instant::now());
            ck.save(&path)?;
            let saved = (started.elapsed().as_secs_f64(), std::fs::metadata(&path)?.len());
            let (step, wall, replay) = (self.env_steps, self.wall_s(), self.replay.len());
            if let Some(log) = &mut self.resources {
                log.row(step, wall, replay, saved)?;
            }
            return Ok(());
        }
        // A pipeline's learner hands its part of the run's checkpoint to its process.
        let iteration = self.env_steps / self.config.pipeline.steps_per_iteration() - 1;
        match &mut self.part_sink {
            Some(sink) => sink(iteration, &ck),
            None => anyhow::bail!("a pipeline's learner has nowhere to put its checkpoint"),
        }
    }

    fn checkpoint_state(&mut self) -> anyhow::Result<Checkpoint> {
        let mut metrics_bytes = Vec::with_capacity(MetricStreams::NAMES.len());
        for (name, w) in self.streams.named() {
            if let Some(w) = w {
                metrics_bytes.push((name.to_string(), w.flush()?));
            }
        }
        let ck = Checkpoint {
            algo: self.config.run.algo.name().to_string(),
            task: self.config.run.task.clone(),
            seed: self.config.run.seed,
            env_steps: self.env_steps,
            episodes: self.episodes,
            evals: self.evals,
            sac: self.sac.state.clone(),
            replay: self.replay.clone(),
            actors: self.actors.iter().map(Actor::state).collect(),
            episodes_in_flight: self.episodes_in_flight.clone(),
            interval: self.interval.clone(),
            last_eval: self.last_eval.clone(),
            best_eval_mean: self.best_eval_mean,
            model_based: self.model_based.as_ref().map(ModelBased::state),
            wall_s: self.wall_s(),
            metrics_bytes,
        };
        Ok(ck)
    }

    fn write_policy_snapshot(&self) -> anyhow::Result<()> {
        let policy = snapshot::encode(self.sac.nets.policy.layout(), &self.sac.state.policy);
        super::run_dir::write_atomically(&self.dir.policy_snapshot(self.env_steps), &policy)
    }

    /// Checksums of the parameters as they stand.
    pub fn checksums(&self) -> ParamChecksums {
        let mut critic = Vec::new();
        self.sac.state.critic_vector(&mut critic);
        let mb = self.model_based.as_ref();
        ParamChecksums {
            policy: checksum_hex(&self.sac.state.policy),
            critic: checksum_hex(&critic),
            weights: self.weight_params().map(checksum_hex),
            ensemble: mb.map(|m| checksum_hex(m.imagination.model_params())),
        }
    }

    /// The run's `summary.json` as it stands.
    pub fn summary(&self, build: &str) -> Summary {
        let last = self.last_eval.as_ref();
        Summary {
            algo: self.config.run.algo.name().to_string(),
            task: self.config.run.task.clone(),
            seed: self.config.run.seed,
            env_steps: self.env_steps,
            updates: self.sac.state.updates,
            episodes: self.episodes,
            final_eval_return_mean: last.map_or(f64::NAN, |e| e.return_mean),
            final_eval_return_std: last.map_or(f64::NAN, |e| e.return_std),
            best_eval_return_mean: self.best_eval_mean,
            wall_s: self.wall_s(),
            build: build.to_string(),
            gemm_kernel: crate::nn::gemm_kernel().to_string(),
            gemm_kernels: Vec::new(),
            checksums: self.checksums(),
        }
    }
}
