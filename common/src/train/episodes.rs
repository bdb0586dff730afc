//! Training episodes, followed from the real transitions as every consumer of the `real`
//! channel sees them: each actor's return and length so far, and the mean critic loss of the
//! real updates during its episode (the paper's Figure 5, for every algorithm).

use std::ops::Range;

use serde::{Deserialize, Serialize};

use super::real_batch::RealBatch;

/// A training episode that ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    /// The actor whose episode it was.
    pub actor: usize,
    /// The number of the episode's last transition plus one (with one actor: the env steps
    /// taken).
    pub env_step: u64,
    /// The undiscounted return.
    pub episode_return: f64,
    /// Steps.
    pub length: u64,
    /// Mean `J_Q` of the real updates during the episode, if any ran.
    pub real_critic_loss: Option<f64>,
}

/// An actor's episode in flight.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInFlight {
    /// Return so far.
    pub episode_return: f64,
    /// Steps so far.
    pub length: u64,
    /// Sum of the real updates' `J_Q` since it began.
    pub real_critic_sum: f64,
    /// Their number.
    pub real_critic_count: u64,
}

/// Every actor's episode in flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episodes {
    actors: Vec<EpisodeInFlight>,
}

impl Episodes {
    /// `actors` episodes, none begun.
    pub fn new(actors: usize) -> Self {
        Self { actors: vec![EpisodeInFlight::default(); actors] }
    }

    /// The number of actors followed.
    pub fn actors(&self) -> usize {
        self.actors.len()
    }

    /// Follows the rows `rows` of `batch`, actor `actor`'s transitions numbered from `first`;
    /// appends the episodes that end to `ends`.
    pub fn follow(
        &mut self,
        actor: usize,
        first: u64,
        batch: &RealBatch,
        rows: Range<usize>,
        ends: &mut Vec<EpisodeEnd>,
    ) {
        let episode = &mut self.actors[actor];
        for (k, i) in rows.enumerate() {
            let (t, reward) = batch.get(i);
            episode.episode_return += reward;
            episode.length += 1;
            if t.terminated || t.truncated {
                let done = std::mem::take(episode);
                ends.push(EpisodeEnd {
                    actor,
                    env_step: first + k as u64 + 1,
                    episode_return: done.episode_return,
                    length: done.length,
                    real_critic_loss: (done.real_critic_count > 0)
                        .then(|| done.real_critic_sum / done.real_critic_count as f64),
                });
            }
        }
    }

    /// Counts a real update's critic loss in every episode in flight.
    pub fn add_real_critic(&mut self, loss: f64) {
        for episode in &mut self.actors {
            episode.real_critic_sum += loss;
            episode.real_critic_count += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::Transition;

    fn batch(rewards: &[f64], ends: &[bool]) -> RealBatch {
        let mut b = RealBatch::new(1, 1);
        for (&r, &end) in rewards.iter().zip(ends) {
            let t = Transition {
                obs: &[0.0],
                action: &[0.0],
                reward: 0.0,
                next_obs: &[0.0],
                terminated: end,
                truncated: false,
            };
            b.push(&t, r);
        }
        b
    }

    #[test]
    fn episodes_end_where_the_flags_say_with_their_exact_return_and_critic_loss() {
        let mut episodes = Episodes::new(2);
        let mut ends = Vec::new();
        let b = batch(&[0.1, 0.2, 0.3, 1.0], &[false, true, false, false]);
        episodes.follow(0, 10, &b, 0..2, &mut ends);
        episodes.follow(1, 12, &b, 2..4, &mut ends);
        assert_eq!(ends.len(), 1);
        assert_eq!((ends[0].actor, ends[0].env_step, ends[0].length), (0, 12, 2));
        assert_eq!(ends[0].episode_return, 0.1 + 0.2);
        assert_eq!(ends[0].real_critic_loss, None);
        episodes.add_real_critic(2.0);
        episodes.add_real_critic(4.0);
        let last = batch(&[0.5], &[true]);
        episodes.follow(1, 14, &last, 0..1, &mut ends);
        assert_eq!((ends[1].actor, ends[1].env_step, ends[1].length), (1, 15, 3));
        assert_eq!(ends[1].episode_return, 0.3 + 1.0 + 0.5);
        assert_eq!(ends[1].real_critic_loss, Some(3.0));
    }
}
