//! The learner role of Algorithm 1: the replay buffer, SAC's critics, policy and temperature,
//! the imaginary pool and a replica of the weight network, and the run's metrics. Each
//! iteration it takes the real rows, the weights after a meta step, the training rollouts and
//! the probes, runs the `K` weighted imaginary updates and the real ones, and logs,
//! evaluates and says when a checkpoint is due. It owns no ensemble and takes no meta step:
//! those are [`ModelTrainer`](super::model_trainer::ModelTrainer)'s and
//! [`WeightMeta`](super::weight_meta::WeightMeta)'s. The single process composes them
//! ([`Trainer`](super::Trainer)); the learner process runs it alone.

mod iteration;
mod rows;

use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

pub use rows::IntervalStats;

use super::episodes::{EpisodeEnd, Episodes};
use super::evaluate::EvalResult;
use super::imaginary_learner::ImaginaryLearner;
use super::metric_streams::MetricStreams;
use super::run_dir::{ParamChecksums, RunDir, Summary, checksum_hex};
use super::sac_step::Minibatch;
use super::schedule::learns_weights;
use super::tensorboard::{self, SharedEventFile};
use super::weight_meta::initial_reweighter;
use crate::algo::pool::ImaginaryPool;
use crate::algo::reweight::{ReweightState, Reweighter};
use crate::algo::sac::{Sac, SacNets, SacState};
use crate::config::Config;
use crate::env::{Task, make_task};
use crate::nn::snapshot;
use crate::replay::{Batch, ReplayBuffer};

/// Where a learner runs, which decides the metrics streams it writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Deployment {
    /// `rewsac train`: every stream, `model` and `resources` included.
    SingleProcess,
    /// The learner process of a pipeline: every stream but `model` (the model-trainer's)
    /// and `resources`.
    Pipeline,
}

/// What a checkpoint holds of the learner (in a pipeline, the learner's part).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// Algorithm name.
    pub algo: String,
    /// Task name.
    pub task: String,
    /// Seed.
    pub seed: u64,
    /// Env steps taken.
    pub env_steps: u64,
    /// Training episodes finished.
    pub episodes: u64,
    /// Evaluations run.
    pub evals: u64,
    /// Critics, policy, temperature and their optimisers.
    pub sac: SacState<f32>,
    /// The real transitions.
    pub replay: ReplayBuffer,
    /// Every actor's episode in flight.
    pub episodes_in_flight: Episodes,
    /// Metric sums since the last `train.jsonl` row.
    pub interval: IntervalStats,
    /// The newest evaluation.
    pub last_eval: Option<EvalResult>,
    /// The best evaluation mean so far.
    pub best_eval_mean: f64,
    /// The imaginary pool (PE-SAC, ReW-PE-SAC).
    pub pool: Option<ImaginaryPool>,
    /// The replica of the weight network (ReW-PE-SAC with `reweight.learn`).
    pub reweight: Option<ReweightState>,
    /// Wall-clock seconds of training so far.
    pub wall_s: f64,
    /// Byte length of every metrics stream it writes (resume truncates to it).
    pub metrics_bytes: Vec<(String, u64)>,
}

impl LearnerState {
    /// That the state is of `config`'s run (algorithm, task and seed), before anything of the
    /// run in `root` is touched.
    ///
    /// # Errors
    /// Naming both runs, if it is another's.
    pub fn check_run(&self, config: &Config, root: &Path) -> anyhow::Result<()> {
        let (algo, task, seed) = (config.run.algo.name(), &config.run.task, config.run.seed);
        if self.task != *task || self.seed != seed || self.algo != algo {
            anyhow::bail!(
                "the checkpoint in {} is {} on {} with seed {}, but the config asks for {algo} on {task} with seed {seed}",
                root.display(),
                self.algo,
                self.task,
                self.seed,
            );
        }
        Ok(())
    }
}

/// The learner of a run.
pub struct Learner {
    config: Config,
    dir: RunDir,
    /// Evaluation episodes.
    eval_task: Box<dyn Task>,
    sac: Sac<f32>,
    replay: ReplayBuffer,
    /// The imaginary pool and its updates (PE-SAC, ReW-PE-SAC).
    imaginary: Option<ImaginaryLearner>,
    /// The replica of weight-meta's weight network (ReW-PE-SAC with `reweight.learn`).
    reweighter: Option<Reweighter>,
    streams: MetricStreams,
    events: SharedEventFile,
    env_steps: u64,
    episodes: u64,
    evals: u64,
    episodes_in_flight: Episodes,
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
    ends: Vec<EpisodeEnd>,
    batch: Batch,
    minibatch: Minibatch<f32>,
}

impl Learner {
    /// The learner of a fresh run of `config` in the run directory `root` (which exists):
    /// the networks from the learner's initialisation stream, everything else empty.
    ///
    /// # Errors
    /// If the task cannot be built or a metrics stream cannot be opened.
    pub fn new(config: &Config, root: &Path, deployment: Deployment) -> anyhow::Result<Self> {
        let eval_task = make_task(&config.run.task)?;
        let (obs, act) = (eval_task.spec().obs_dim, eval_task.spec().act_dim);
        let sac = Sac::initial(obs, act, &config.sac, config.run.seed);
        let replay = ReplayBuffer::new(obs, act, config.replay.capacity)?;
        let imaginary = config.run.algo.is_model_based().then(|| ImaginaryLearner::new(config));
        let reweighter = learns_weights(config).then(|| initial_reweighter(config, obs, act));
        let parts = Parts { eval_task, sac, replay, imaginary, reweighter };
        Self::assemble(config, RunDir::at(root), parts, &[], deployment)
    }

    /// The learner of the run in `root`, continued from `state`.
    ///
    /// # Errors
    /// If `state` is another run's or does not fit `config`'s networks.
    pub fn restore(
        config: &Config,
        root: &Path,
        state: LearnerState,
        deployment: Deployment,
    ) -> anyhow::Result<Self> {
        state.check_run(config, root)?;
        let (algo, task) = (config.run.algo.name(), &config.run.task);
        let eval_task = make_task(task)?;
        let (obs, act) = (eval_task.spec().obs_dim, eval_task.spec().act_dim);
        let nets = SacNets::for_config(obs, act, &config.sac);
        if nets.twin_len() != state.sac.q.len()
            || nets.policy.num_params() != state.sac.policy.len()
        {
            anyhow::bail!(
                "the checkpoint's networks do not match [sac] hidden = {:?}",
                config.sac.hidden
            );
        }
        let sac = Sac::from_state(nets, state.sac, &config.sac);
        let imaginary = match (config.run.algo.is_model_based(), state.pool) {
            (true, Some(pool)) => Some(ImaginaryLearner::with_pool(pool)),
            (false, None) => None,
            _ => anyhow::bail!("the checkpoint's model-based state does not match --algo"),
        };
        let reweighter = match (learns_weights(config), state.reweight) {
            (true, Some(s)) => Some(
                Reweighter::restore(obs, act, &config.reweight, s).map_err(anyhow::Error::msg)?,
            ),
            (false, None) => None,
            _ => anyhow::bail!(
                "the checkpoint's weight network does not match --algo {algo} with reweight.learn = {}",
                config.reweight.learn
            ),
        };
        let parts = Parts { eval_task, sac, replay: state.replay, imaginary, reweighter };
        let dir = RunDir::at(root);
        let mut learner = Self::assemble(config, dir, parts, &state.metrics_bytes, deployment)?;
        learner.env_steps = state.env_steps;
        learner.episodes = state.episodes;
        learner.evals = state.evals;
        learner.episodes_in_flight = state.episodes_in_flight;
        learner.interval = state.interval;
        learner.last_eval = state.last_eval;
        learner.best_eval_mean = state.best_eval_mean;
        learner.wall_before = state.wall_s;
        learner.interval_first_step = state.env_steps;
        learner.interval_first_update = learner.sac.state.updates;
        Ok(learner)
    }

    fn assemble(
        config: &Config,
        dir: RunDir,
        parts: Parts,
        keep: &[(String, u64)],
        deployment: Deployment,
    ) -> anyhow::Result<Self> {
        let names = Self::stream_names(deployment);
        let mut streams = MetricStreams::open(&dir, keep, &names)?;
        let events = open_tensorboard(&dir, &mut streams, deployment)?;
        let Parts { eval_task, sac, replay, imaginary, reweighter } = parts;
        Ok(Self {
            config: config.clone(),
            dir,
            eval_task,
            sac,
            replay,
            imaginary,
            reweighter,
            streams,
            events,
            env_steps: 0,
            episodes: 0,
            evals: 0,
            episodes_in_flight: Episodes::new(config.pipeline.actors),
            interval: IntervalStats::default(),
            last_eval: None,
            best_eval_mean: f64::NEG_INFINITY,
            wall_before: 0.0,
            started: Instant::now(),
            interval_started: Instant::now(),
            interval_first_update: 0,
            interval_first_step: 0,
            ends: Vec::new(),
            batch: Batch::default(),
            minibatch: Minibatch::default(),
        })
    }

    /// The metrics streams a learner writes: all of them, but `model` in a pipeline (the
    /// model-trainer writes it).
    pub fn stream_names(deployment: Deployment) -> Vec<&'static str> {
        let names = MetricStreams::NAMES.into_iter();
        names.filter(|&s| deployment == Deployment::SingleProcess || s != "model").collect()
    }

    /// The learner's state for a checkpoint, with every stream flushed; writes the policy
    /// snapshot of the env step too (`checkpoints/policy-<step>.bin`).
    ///
    /// # Errors
    /// If a stream cannot be flushed or the snapshot cannot be written.
    pub fn checkpoint(&mut self) -> anyhow::Result<LearnerState> {
        let mut metrics_bytes = Vec::with_capacity(MetricStreams::NAMES.len());
        for (name, w) in self.streams.named() {
            if let Some(w) = w {
                metrics_bytes.push((name.to_string(), w.flush()?));
            }
        }
        let policy = snapshot::encode(self.sac.nets.policy.layout(), &self.sac.state.policy);
        super::run_dir::write_atomically(&self.dir.policy_snapshot(self.env_steps), &policy)?;
        Ok(LearnerState {
            algo: self.config.run.algo.name().to_string(),
            task: self.config.run.task.clone(),
            seed: self.config.run.seed,
            env_steps: self.env_steps,
            episodes: self.episodes,
            evals: self.evals,
            sac: self.sac.state.clone(),
            replay: self.replay.clone(),
            episodes_in_flight: self.episodes_in_flight.clone(),
            interval: self.interval.clone(),
            last_eval: self.last_eval.clone(),
            best_eval_mean: self.best_eval_mean,
            pool: self.imaginary.as_ref().map(|i| i.pool.clone()),
            reweight: self.reweighter.as_ref().map(|r| r.state.clone()),
            wall_s: self.wall_s(),
            metrics_bytes,
        })
    }

    /// Env steps taken.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Return of the last finished training episode.
    pub fn last_return(&self) -> Option<f64> {
        self.interval.last_return
    }

    /// Mean return of the last evaluation.
    pub fn last_eval_mean(&self) -> Option<f64> {
        self.last_eval.as_ref().map(|e| e.return_mean)
    }

    /// Whether it learns from imagined rollouts too (PE-SAC, ReW-PE-SAC).
    pub fn is_model_based(&self) -> bool {
        self.imaginary.is_some()
    }

    /// The SAC learner (critics, policy, temperature).
    pub fn sac(&self) -> &Sac<f32> {
        &self.sac
    }

    /// The real transitions.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }

    /// The learner's networks and its replay buffer, for the single process's other roles:
    /// the actors act and the model-trainer imagines with the policy, weight-meta reads the
    /// critics (none of them changes a parameter).
    pub fn shared(&mut self) -> (&mut Sac<f32>, &ReplayBuffer) {
        (&mut self.sac, &self.replay)
    }

    /// The replica of the weight network's state (a pipeline's learner decodes weight-meta's
    /// snapshots into it).
    pub fn weights_mut(&mut self) -> Option<&mut ReweightState> {
        Some(&mut self.reweighter.as_mut()?.state)
    }

    /// The event file its streams write to (the single process adds `resources`).
    pub fn events(&self) -> SharedEventFile {
        self.events.clone()
    }

    /// Its metrics streams (the single process writes the model-trainer's rows to `model`).
    pub(super) fn streams_mut(&mut self) -> &mut MetricStreams {
        &mut self.streams
    }

    fn wall_s(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    /// Checksums of the learner's parameters (the ensemble is the model-trainer's).
    pub fn checksums(&self) -> ParamChecksums {
        let mut critic = Vec::new();
        self.sac.state.critic_vector(&mut critic);
        ParamChecksums {
            policy: checksum_hex(&self.sac.state.policy),
            critic: checksum_hex(&critic),
            weights: self.reweighter.as_ref().map(|r| checksum_hex(&r.state.theta_w)),
            ensemble: None,
        }
    }

    /// The run's `summary.json` as the learner sees it (no ensemble checksum).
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

/// What a learner is built around, fresh or restored.
struct Parts {
    eval_task: Box<dyn Task>,
    sac: Sac<f32>,
    replay: ReplayBuffer,
    imaginary: Option<ImaginaryLearner>,
    reweighter: Option<Reweighter>,
}

/// Opens the process's TensorBoard event file — replaying the streams it writes, as they
/// stand after [`MetricStreams::open`] cut them back, into a new file in place of its old
/// ones — and has every stream write its rows to it too.
fn open_tensorboard(
    dir: &RunDir,
    streams: &mut MetricStreams,
    deployment: Deployment,
) -> anyhow::Result<SharedEventFile> {
    let (process, expected) = match deployment {
        Deployment::SingleProcess => tensorboard::TRAIN_PROCESS,
        Deployment::Pipeline => tensorboard::PIPELINE_PROCESSES[0],
    };
    let mut names: Vec<&str> =
        (streams.named().into_iter()).filter_map(|(name, w)| w.as_ref().map(|_| name)).collect();
    if deployment == Deployment::SingleProcess {
        names.push("resources");
    }
    debug_assert_eq!(names, expected, "the streams of {process}");
    let events = tensorboard::EventFile::shared_for_process(dir, process, &names)?;
    for (name, w) in streams.named() {
        if let Some(w) = w {
            w.mirror_to(events.clone(), name);
        }
    }
    Ok(events)
}
