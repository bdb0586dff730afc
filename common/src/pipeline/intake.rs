//! Receiving one iteration's inputs in `sync` mode: every frame must belong to the iteration
//! the process is in, and the actors' real rows are merged in actor-id order, whatever order
//! they arrived in, so every replica of the replay buffer is the same.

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

/// The `real` channel of a consumer, gathering one frame per actor an iteration.
pub struct RealIntake {
    sub: FrameSubscriber<f32>,
    per_actor: Vec<RealBatch>,
    arrived: Vec<bool>,
    merged: RealBatch,
}

impl RealIntake {
    /// Gathers the frames of `actors` actors on `sub`, for a task of these dimensions.
    pub fn new(sub: FrameSubscriber<f32>, actors: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            sub,
            per_actor: vec![RealBatch::new(obs_dim, act_dim); actors],
            arrived: vec![false; actors],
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
    /// If an actor's frame does not arrive in time, belongs to another iteration, comes twice,
    /// names an unknown actor or holds rows of another task.
    pub fn receive(&mut self, iteration: u64) -> anyhow::Result<&RealBatch> {
        self.arrived.iter_mut().for_each(|a| *a = false);
        for _ in 0..self.per_actor.len() {
            let frame = recv_at(&self.sub, iteration)?;
            let h = *frame.header();
            let actor = h.producer as usize;
            if actor >= self.per_actor.len() || self.arrived[actor] {
                anyhow::bail!(
                    "{}: a second frame, or one of an unknown actor ({actor} of {}), in iteration \
                     {iteration}",
                    self.sub.service(),
                    self.per_actor.len()
                );
            }
            self.arrived[actor] = true;
            let rows = &mut self.per_actor[actor];
            rows.clear();
            rows.extend_from_table(frame.payload(), h.width as usize)?;
        }
        self.merged.clear();
        for rows in &self.per_actor {
            self.merged.extend_from_table(rows.as_slice(), rows.width())?;
        }
        Ok(&self.merged)
    }
}
