//! The single-process training loop: interact, store, update, log, evaluate, checkpoint.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::checkpoint::Checkpoint;
use super::evaluate::{CriticCheck, EvalResult, evaluate};
use super::metrics::MetricsWriter;
use super::model_based::ModelBased;
use super::run_dir::{RunDir, Summary};
use super::sac_step::{Minibatch, explore, real_update};
use crate::algo::sac::{Sac, SacStats};
use crate::config::{Algo, Config};
use crate::env::{Task, make_task};
use crate::nn::snapshot;
use crate::replay::{Batch, ReplayBuffer, Transition};
use crate::rng::{Role, stream};

/// How a call to [`train`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The configured number of steps was reached; `summary.json` is written.
    Completed(Summary),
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
    #[serde(rename = "return")]
    episode_return: f64,
    length: u64,
}

/// One row of `metrics/eval.jsonl`: the evaluation and the critics' check against it.
#[derive(Debug, Serialize)]
struct EvalRow<'a> {
    #[serde(flatten)]
    result: &'a EvalResult,
    #[serde(flatten)]
    critic: Option<CriticCheck>,
}

const STREAMS: [&str; 4] = ["train", "episodes", "eval", "model"];

/// The mutable state of a run; a [`Checkpoint`] is a copy of it.
struct Run {
    config: Config,
    dir: RunDir,
    task: Box<dyn Task>,
    eval_task: Box<dyn Task>,
    sac: Sac<f32>,
    replay: ReplayBuffer,
    /// The ensemble and the imaginary pool (PE-SAC).
    model_based: Option<ModelBased>,
    writers: Vec<MetricsWriter>,
    env_steps: u64,
    episodes: u64,
    evals: u64,
    episode_return: f64,
    episode_length: u64,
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
}

/// Trains `config` (SAC or PE-SAC), writing the run directory; resumes from its latest
/// checkpoint if asked.
pub fn train(config: &Config, options: TrainOptions<'_>) -> anyhow::Result<Outcome> {
    if config.run.algo == Algo::RewPeSac {
        anyhow::bail!(
            "--algo rew-pe-sac is not implemented yet (issue 6); use --algo sac or --algo pe-sac"
        );
    }
    let mut run = if options.resume {
        Run::resume(config, options.run_dir)?
    } else {
        Run::fresh(config, options.run_dir)?
    };
    let total = config.run.steps;
    let mut buffers = StepBuffers::new(run.task.spec().obs_dim, run.task.spec().act_dim);
    while run.env_steps < total {
        if options.stop.load(Ordering::Relaxed) {
            run.checkpoint()?;
            return Ok(Outcome::Interrupted { env_steps: run.env_steps });
        }
        run.interact(&mut buffers)?;
        if run.env_steps >= config.sac.random_steps {
            run.learn(&mut buffers.batch, &mut buffers.minibatch)?;
        }
        let at = |every: u64| run.env_steps.is_multiple_of(every) || run.env_steps == total;
        let (log_now, eval_now, checkpoint_now) =
            (at(config.log.train_every), at(config.eval.every), at(config.checkpoint.every));
        if log_now {
            run.log_train_row()?;
        }
        if eval_now {
            run.evaluate()?;
        }
        if checkpoint_now {
            run.checkpoint()?;
        }
        (options.progress)(&Progress {
            env_steps: run.env_steps,
            total_steps: total,
            last_return: run.interval.last_return,
            last_eval: run.last_eval.as_ref().map(|e| e.return_mean),
        });
    }
    let summary = run.summary(options.build);
    run.dir.write_summary(&summary)?;
    Ok(Outcome::Completed(summary))
}

/// The per-step buffers of the loop, allocated once.
struct StepBuffers {
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    unit: Vec<f32>,
    action: Vec<f64>,
    batch: Batch,
    minibatch: Minibatch<f32>,
}

impl StepBuffers {
    fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs: vec![0.0; obs_dim],
            next_obs: vec![0.0; obs_dim],
            unit: vec![0.0; act_dim],
            action: vec![0.0; act_dim],
            batch: Batch::default(),
            minibatch: Minibatch::default(),
        }
    }
}

impl Run {
    /// One env step: uniform random actions during `sac.random_steps`, then the policy's
    /// samples; the transition goes to the replay buffer, a finished episode is logged.
    fn interact(&mut self, b: &mut StepBuffers) -> anyhow::Result<()> {
        let spec = self.task.spec();
        self.task.observation_f32(&mut b.obs);
        let (seed, random_steps) = (self.config.run.seed, self.config.sac.random_steps);
        explore(&mut self.sac, &b.obs, seed, self.env_steps, random_steps, &mut b.unit);
        spec.action_from_unit(&b.unit, &mut b.action);
        let step = self.task.step(&b.action)?;
        self.task.observation_f32(&mut b.next_obs);
        self.replay.push(Transition {
            obs: &b.obs,
            action: &b.unit,
            reward: step.reward as f32,
            next_obs: &b.next_obs,
            terminated: step.terminated,
            truncated: step.truncated,
        })?;
        self.env_steps += 1;
        self.episode_return += step.reward;
        self.episode_length += 1;
        if step.terminated || step.truncated {
            self.end_episode()?;
        }
        Ok(())
    }

    /// The updates of one env step: SAC's `sac.updates_per_step` real ones, or PE-SAC's
    /// refit, imagination, `K` imaginary and `imagine.real_updates_per_step` real ones
    /// (Algorithm 1 without the weight block).
    fn learn(&mut self, batch: &mut Batch, minibatch: &mut Minibatch<f32>) -> anyhow::Result<()> {
        let config = &self.config;
        let real_updates = match self.model_based.as_mut() {
            None => config.sac.updates_per_step,
            Some(mb) => {
                let since_random = self.env_steps - config.sac.random_steps;
                if since_random.is_multiple_of(config.model.train_every) {
                    let report = mb.refit(config, &self.replay);
                    self.writers[3].write(&mb.row(self.env_steps, &report))?;
                }
                let task = self.task.as_ref();
                mb.imagine(config, self.env_steps, task, &self.replay, &mut self.sac)?;
                for _ in 0..config.imagine.updates_per_step {
                    if let Some(stats) = mb.update(config, &mut self.sac) {
                        self.interval.add_update(&stats);
                    }
                }
                config.imagine.real_updates_per_step
            }
        };
        for _ in 0..real_updates {
            let (seed, n) = (config.run.seed, config.sac.batch_size);
            let stats = real_update(&mut self.sac, &self.replay, seed, n, batch, minibatch)?;
            self.interval.add_update(&stats);
        }
        Ok(())
    }

    fn fresh(config: &Config, root: &Path) -> anyhow::Result<Self> {
        let dir = RunDir::create(root, config)?;
        let mut task = make_task(&config.run.task)?;
        task.reset(&mut stream(config.run.seed, Role::Reset, 0));
        let spec = task.spec().clone();
        let sac = Sac::new(
            spec.obs_dim,
            spec.act_dim,
            &config.sac,
            &mut stream(config.run.seed, Role::Learner, u64::MAX),
        );
        let replay = ReplayBuffer::new(spec.obs_dim, spec.act_dim, config.replay.capacity)?;
        let writers = Self::open_writers(&dir, &[])?;
        Self::assemble(config, dir, task, sac, replay, writers)
    }

    fn resume(config: &Config, root: &Path) -> anyhow::Result<Self> {
        let dir = RunDir::at(root);
        let ck = Checkpoint::load(&dir.latest_checkpoint())?;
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
        let mut task = make_task(&config.run.task)?;
        task.restore_state(&ck.task_state)?;
        let spec = task.spec().clone();
        let nets = crate::algo::sac::SacNets::for_config(spec.obs_dim, spec.act_dim, &config.sac);
        if nets.twin_len() != ck.sac.q.len() || nets.policy.num_params() != ck.sac.policy.len() {
            anyhow::bail!(
                "the checkpoint's networks do not match [sac] hidden = {:?}",
                config.sac.hidden
            );
        }
        let sac = Sac::from_state(nets, ck.sac, &config.sac);
        let writers = Self::open_writers(&dir, &ck.metrics_bytes)?;
        let mut run = Self::assemble(config, dir, task, sac, ck.replay, writers)?;
        run.env_steps = ck.env_steps;
        run.episodes = ck.episodes;
        run.evals = ck.evals;
        run.episode_return = ck.episode_return;
        run.episode_length = ck.episode_length;
        run.interval = ck.interval;
        run.last_eval = ck.last_eval;
        run.best_eval_mean = ck.best_eval_mean;
        run.wall_before = ck.wall_s;
        match (run.model_based.as_mut(), ck.model_based) {
            (Some(mb), Some(state)) => mb.restore(state)?,
            (None, None) => {}
            _ => anyhow::bail!("the checkpoint's model-based state does not match --algo"),
        }
        run.interval_first_step = ck.env_steps;
        run.interval_first_update = run.sac.state.updates;
        Ok(run)
    }

    fn assemble(
        config: &Config,
        dir: RunDir,
        task: Box<dyn Task>,
        sac: Sac<f32>,
        replay: ReplayBuffer,
        writers: Vec<MetricsWriter>,
    ) -> anyhow::Result<Self> {
        let eval_task = make_task(&config.run.task)?;
        let spec = task.spec();
        let model_based = (config.run.algo == Algo::PeSac)
            .then(|| ModelBased::new(config, spec.obs_dim, spec.act_dim));
        Ok(Self {
            config: config.clone(),
            dir,
            task,
            eval_task,
            sac,
            replay,
            model_based,
            writers,
            env_steps: 0,
            episodes: 0,
            evals: 0,
            episode_return: 0.0,
            episode_length: 0,
            interval: IntervalStats::default(),
            last_eval: None,
            best_eval_mean: f64::NEG_INFINITY,
            wall_before: 0.0,
            started: Instant::now(),
            interval_started: Instant::now(),
            interval_first_update: 0,
            interval_first_step: 0,
        })
    }

    fn open_writers(dir: &RunDir, keep: &[(String, u64)]) -> anyhow::Result<Vec<MetricsWriter>> {
        STREAMS
            .iter()
            .map(|name| {
                let bytes = keep.iter().find(|(n, _)| n == name).map_or(0, |(_, b)| *b);
                Ok(MetricsWriter::open(&dir.metrics_path(name), bytes)?)
            })
            .collect()
    }

    fn wall_s(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    fn end_episode(&mut self) -> anyhow::Result<()> {
        let row = EpisodeRow {
            env_step: self.env_steps,
            episode: self.episodes,
            episode_return: self.episode_return,
            length: self.episode_length,
        };
        self.writers[1].write(&row)?;
        let i = &mut self.interval;
        i.episodes += 1;
        i.return_sum += self.episode_return;
        i.length_sum += self.episode_length;
        i.last_return = Some(self.episode_return);
        self.episodes += 1;
        self.episode_return = 0.0;
        self.episode_length = 0;
        self.task.reset(&mut stream(self.config.run.seed, Role::Reset, self.episodes));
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
            imaginary_pool_size: self.model_based.as_ref().map(|m| m.pool.len()),
            model_fits: self.model_based.as_ref().map(|m| m.fits),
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
        self.writers[0].write(&row)?;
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
        self.writers[2].write(&EvalRow { result: &result, critic })?;
        self.evals += 1;
        self.best_eval_mean = self.best_eval_mean.max(result.return_mean);
        self.last_eval = Some(result);
        Ok(())
    }

    fn checkpoint(&mut self) -> anyhow::Result<()> {
        let mut metrics_bytes = Vec::with_capacity(STREAMS.len());
        for (name, w) in STREAMS.iter().zip(&mut self.writers) {
            metrics_bytes.push((name.to_string(), w.flush()?));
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
            task_state: self.task.save_state(),
            episode_return: self.episode_return,
            episode_length: self.episode_length,
            interval: self.interval.clone(),
            last_eval: self.last_eval.clone(),
            best_eval_mean: self.best_eval_mean,
            model_based: self.model_based.as_ref().map(ModelBased::state),
            wall_s: self.wall_s(),
            metrics_bytes,
        };
        let policy = snapshot::encode(self.sac.nets.policy.layout(), &self.sac.state.policy);
        super::run_dir::write_atomically(&self.dir.policy_snapshot(self.env_steps), &policy)?;
        ck.save(&self.dir.latest_checkpoint())
    }

    fn summary(&self, build: &str) -> Summary {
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
        }
    }
}
