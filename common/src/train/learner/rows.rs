//! The learner's metrics rows: `train.jsonl` (interval means), `episodes.jsonl` and
//! `eval.jsonl`, and the evaluation that makes the last.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::Learner;
use crate::algo::sac::SacStats;
use crate::train::episodes::EpisodeEnd;
use crate::train::evaluate::{CriticCheck, EvalResult, evaluate};
use crate::train::metric_streams::write_row;
use crate::train::schedule;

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
    pub(super) last_return: Option<f64>,
}

impl IntervalStats {
    pub(super) fn add_update(&mut self, s: &SacStats) {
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

impl Learner {
    pub(super) fn end_episode(&mut self, end: EpisodeEnd) -> anyhow::Result<()> {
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

    pub(super) fn log_train_row(&mut self) -> anyhow::Result<()> {
        let secs = self.interval_started.elapsed().as_secs_f64().max(1e-9);
        let i = &self.interval;
        let episodes = (i.episodes > 0).then_some(i.episodes as f64);
        let row = TrainRow {
            env_step: self.env_steps,
            episodes: self.episodes,
            updates: self.sac.state.updates,
            replay_size: self.replay.len(),
            imaginary_pool_size: self.imaginary.as_ref().map(|m| m.pool.len()),
            // Counted from the schedule: the model-trainer fits, not the learner.
            model_fits: (self.imaginary.as_ref())
                .map(|_| schedule::fits_by(&self.config, self.env_steps)),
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

    pub(super) fn evaluate(&mut self) -> anyhow::Result<()> {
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
}
