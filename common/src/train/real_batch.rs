//! An iteration's real transitions as one flat `[f32]` table: what an actor publishes on the
//! `real` channel, and what every consumer appends to its replica of the replay buffer.
//!
//! Row layout: `s` (obs_dim), `a` in `[−1, 1]^A` (act_dim), `r` as an f64 in two words (its
//! low and high 32 bits), `s'` (obs_dim), `terminated`, `truncated` (0 or 1). The reward is
//! exact so that every consumer sums the same episode returns as the actor; the replay
//! buffer takes it rounded to f32.

use crate::replay::{ReplayBuffer, ReplayError, Transition};

/// Real transitions of one iteration, row after row.
#[derive(Debug, Clone, Default)]
pub struct RealBatch {
    obs_dim: usize,
    act_dim: usize,
    rows: Vec<f32>,
}

/// Why a table cannot be read as real transitions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RealBatchError {
    /// Rows of another width: another task's transitions.
    #[error("real transitions of width {found}, this task's are {expected} wide")]
    Width {
        /// The table's row width.
        found: usize,
        /// `2·obs_dim + act_dim + 4`.
        expected: usize,
    },
    /// A flag that is neither 0 nor 1.
    #[error("row {row}: the terminated/truncated flags must be 0 or 1, found {value}")]
    Flag {
        /// The row.
        row: usize,
        /// The value.
        value: f32,
    },
}

impl RealBatch {
    /// An empty batch of a task with these dimensions.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self { obs_dim, act_dim, rows: Vec::new() }
    }

    /// Floats per row.
    pub fn width(&self) -> usize {
        Self::width_of(self.obs_dim, self.act_dim)
    }

    /// Floats per row of a task with these dimensions.
    pub fn width_of(obs_dim: usize, act_dim: usize) -> usize {
        2 * obs_dim + act_dim + 4
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.rows.len() / self.width()
    }

    /// Whether the batch holds no rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The whole table.
    pub fn as_slice(&self) -> &[f32] {
        &self.rows
    }

    /// Empties the batch, keeping its allocation.
    pub fn clear(&mut self) {
        self.rows.clear();
    }

    /// Appends one transition with its exact `reward` (`t.reward` is not read).
    pub fn push(&mut self, t: &Transition<'_>, reward: f64) {
        let bits = reward.to_bits();
        self.rows.extend_from_slice(t.obs);
        self.rows.extend_from_slice(t.action);
        self.rows.push(f32::from_bits(bits as u32));
        self.rows.push(f32::from_bits((bits >> 32) as u32));
        self.rows.extend_from_slice(t.next_obs);
        self.rows.push(f32::from(u8::from(t.terminated)));
        self.rows.push(f32::from(u8::from(t.truncated)));
    }

    /// Appends the rows of `table` (another batch's [`RealBatch::as_slice`], or a received
    /// frame's payload with its row width).
    ///
    /// # Errors
    /// If the rows have another width or a flag is not 0 or 1; then nothing is appended.
    pub fn extend_from_table(&mut self, table: &[f32], width: usize) -> Result<(), RealBatchError> {
        let expected = self.width();
        if width != expected || !table.len().is_multiple_of(expected) {
            return Err(RealBatchError::Width { found: width, expected });
        }
        let flags = [expected - 2, expected - 1];
        for (row, r) in table.chunks_exact(expected).enumerate() {
            if let Some(&value) = flags.iter().map(|&i| &r[i]).find(|&&v| v != 0.0 && v != 1.0) {
                return Err(RealBatchError::Flag { row, value });
            }
        }
        self.rows.extend_from_slice(table);
        Ok(())
    }

    /// Transition `i` (its reward rounded to f32) and its exact reward.
    pub fn get(&self, i: usize) -> (Transition<'_>, f64) {
        let (o, a) = (self.obs_dim, self.act_dim);
        let r = &self.rows[i * self.width()..(i + 1) * self.width()];
        let bits = u64::from(r[o + a].to_bits()) | (u64::from(r[o + a + 1].to_bits()) << 32);
        let reward = f64::from_bits(bits);
        let t = Transition {
            obs: &r[..o],
            action: &r[o..o + a],
            reward: reward as f32,
            next_obs: &r[o + a + 2..2 * o + a + 2],
            terminated: r[2 * o + a + 2] == 1.0,
            truncated: r[2 * o + a + 3] == 1.0,
        };
        (t, reward)
    }

    /// Appends every row to `replay`, in order.
    ///
    /// # Errors
    /// If the replay buffer refuses a transition (other dimensions, non-finite values).
    pub fn push_into(&self, replay: &mut ReplayBuffer) -> Result<(), ReplayError> {
        (0..self.len()).try_for_each(|i| replay.push(self.get(i).0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn transition<'a>(
        obs: &'a [f32],
        action: &'a [f32],
        next: &'a [f32],
        done: bool,
    ) -> Transition<'a> {
        Transition {
            obs,
            action,
            reward: f32::NAN,
            next_obs: next,
            terminated: done,
            truncated: !done,
        }
    }

    #[test]
    fn rows_round_trip_and_reach_the_replay_buffer_in_order() {
        let mut batch = RealBatch::new(2, 1);
        let exact = 0.1f64 + 1e-12;
        batch.push(&transition(&[1.0, 2.0], &[0.5], &[3.0, 4.0], true), -0.5);
        batch.push(&transition(&[5.0, 6.0], &[-0.5], &[7.0, 8.0], false), exact);
        assert_eq!((batch.len(), batch.width()), (2, 9));
        let (second, reward) = batch.get(1);
        assert_eq!(
            (reward, second.reward),
            (exact, exact as f32),
            "exact, and rounded for the replay"
        );
        assert_eq!(
            (second.obs, second.action, second.next_obs),
            (&[5.0, 6.0][..], &[-0.5][..], &[7.0, 8.0][..])
        );
        assert!(!second.terminated && second.truncated && batch.get(0).0.terminated);
        let mut copy = RealBatch::new(2, 1);
        copy.extend_from_table(batch.as_slice(), batch.width()).unwrap();
        let bits = |b: &RealBatch| b.as_slice().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&copy), bits(&batch));
        let mut replay = ReplayBuffer::new(2, 1, 10).unwrap();
        copy.push_into(&mut replay).unwrap();
        assert_eq!(replay.len(), 2);
    }

    #[test]
    fn tables_of_another_task_or_with_bad_flags_are_refused() {
        let mut batch = RealBatch::new(2, 1);
        assert_eq!(
            batch.extend_from_table(&[0.0; 8], 8),
            Err(RealBatchError::Width { found: 8, expected: 9 })
        );
        let mut row = [0.0f32; 9];
        row[7] = 0.5;
        assert_eq!(
            batch.extend_from_table(&row, 9),
            Err(RealBatchError::Flag { row: 0, value: 0.5 })
        );
        assert!(batch.is_empty());
    }
}
