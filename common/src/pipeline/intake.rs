//! Receiving one iteration's inputs in `sync` mode: every frame must belong to the iteration
//! the process is in, and the actors' real rows are merged in actor-id order, whatever order
//! they arrived in, so every replica of the replay buffer is the same.

use std::collections::VecDeque;

use crate::ipc::{Frame, FrameHeader, FrameSubscriber};
use crate::train::real_batch::RealBatch;

/// Checks that a frame on `service` belongs to `iteration`.
///
/// # Errors
/// If it belongs to another: the processes are out of step.
pub fn expect_iteration(header: &FrameHeader, service: &str, iteration: u64) -> anyhow::Result<()> {
    if header.iteration != iteration {
        anyhow::bail!(
            "{service}: a frame of iteration {} arrived in iteration {iteration}; the processes \
             are out of step",
            header.iteration
        );
    }
    Ok(())
}

/// The next frame on `sub`, which must belong to `iteration`.
///
/// # Errors
/// If none arrives before the deadline, or it belongs to another iteration.
pub fn recv_at(sub: &FrameSubscriber<f32>, iteration: u64) -> anyhow::Result<Frame<f32>> {
    let frame = sub.recv()?;
    expect_iteration(frame.header(), sub.service(), iteration)?;
    Ok(frame)
}

/// The `real` channel of a consumer, gathering one frame per actor an iteration. Each actor's
/// frames arrive in order, but an actor may run ahead of another, and of a slow consumer, by
/// several iterations: frames of later iterations wait in their actor's queue.
pub struct RealIntake {
    sub: FrameSubscriber<f32>,
    /// Per actor, the frames received and not yet taken, oldest first.
    queued: Vec<VecDeque<(u64, RealBatch)>>,
    /// Batches to receive into (no allocation once the queues reach their size).
    spare: Vec<RealBatch>,
    merged: RealBatch,
}

impl RealIntake {
    /// Gathers the frames of `actors` actors on `sub`, for a task of these dimensions.
    pub fn new(sub: FrameSubscriber<f32>, actors: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            sub,
            queued: vec![VecDeque::new(); actors],
            spare: vec![RealBatch::new(obs_dim, act_dim); actors],
            merged: RealBatch::new(obs_dim, act_dim),
        }
    }

    /// The subscriber (to connect it).
    pub fn subscriber(&self) -> &FrameSubscriber<f32> {
        &self.sub
    }

    /// Every actor's rows of `iteration`, in actor-id order.
    ///
    /// # Errors
    /// If an actor's frame does not arrive in time, comes out of order, names an unknown actor
    /// or holds rows of another task.
    pub fn receive(&mut self, iteration: u64) -> anyhow::Result<&RealBatch> {
        while let Some(actor) = self.queued.iter().position(|q| q.front().is_none()) {
            let frame = self.sub.recv()?;
            let h = *frame.header();
            let producer = h.producer as usize;
            let Some(queue) = self.queued.get_mut(producer) else {
                anyhow::bail!(
                    "{}: a frame of actor {producer}, but the run has {} actors",
                    self.sub.service(),
                    self.queued.len()
                );
            };
            let expected = queue.back().map_or(iteration, |(t, _)| t + 1);
            if h.iteration != expected {
                anyhow::bail!(
                    "{}: actor {producer} sent iteration {} where {expected} was due (waiting for actor {actor})",
                    self.sub.service(),
                    h.iteration
                );
            }
            let mut rows = self.spare.pop().unwrap_or_else(|| self.merged.clone());
            rows.clear();
            rows.extend_from_table(frame.payload(), h.width as usize)?;
            queue.push_back((h.iteration, rows));
        }
        self.merged.clear();
        for queue in &mut self.queued {
            if let Some((_, rows)) = queue.pop_front() {
                self.merged.extend_from_table(rows.as_slice(), rows.width())?;
                self.spare.push(rows);
            }
        }
        Ok(&self.merged)
    }
}
