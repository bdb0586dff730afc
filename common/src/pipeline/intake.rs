//! Receiving one iteration's inputs in `sync` mode: every frame must belong to the iteration
//! the process is in, and the actors' real rows are merged in actor-id order, so every
//! replica of the replay buffer is the same.

use crate::ipc::{Channel, Endpoint, Frame, FrameHeader, FrameSubscriber, IpcError};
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

/// How old a snapshot may be, from the run's `[pipeline]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Freshness {
    /// `sync`: exactly the iteration Algorithm 1 reads.
    Exact,
    /// `async`: the newest there is, at most this many iterations older than that.
    AtMostStale(u64),
    /// An actor in `async` mode: the newest there is, however old, without waiting.
    Newest,
}

impl Freshness {
    /// The freshness of snapshots in `config`'s run for a process that is (`actor`) or is not
    /// an actor.
    pub fn of(config: &crate::config::Config, actor: bool) -> Self {
        let p = &config.pipeline;
        match (p.mode, actor) {
            (crate::config::PipelineMode::Sync, _) => Freshness::Exact,
            (crate::config::PipelineMode::Async, true) => Freshness::Newest,
            (crate::config::PipelineMode::Async, false) => Freshness::AtMostStale(p.max_staleness),
        }
    }
}

/// A snapshot channel (`policy`, `critic`, `weights`) as one consumer reads it: where
/// Algorithm 1 reads the snapshot of iteration `due`, `sync` takes exactly that one; `async`
/// keeps the one it has while it is at most `max_staleness` iterations older, takes the
/// newest when one arrived, and waits only when what it has is too old.
pub struct SnapshotReader {
    sub: FrameSubscriber<f32>,
    freshness: Freshness,
    /// The iteration of the snapshot in use.
    current: Option<u64>,
}

impl SnapshotReader {
    /// Reads `sub` with `freshness`.
    pub fn new(sub: FrameSubscriber<f32>, freshness: Freshness) -> Self {
        Self { sub, freshness, current: None }
    }

    /// The subscriber (to connect it).
    pub fn subscriber(&self) -> &FrameSubscriber<f32> {
        &self.sub
    }

    /// A newer snapshot to use for iteration `due`, or `None` to keep the one in use. Older
    /// snapshots waiting on the channel are dropped.
    ///
    /// # Errors
    /// If a snapshot does not arrive in time, or (`sync`) belongs to another iteration.
    pub fn take(&mut self, due: u64) -> anyhow::Result<Option<Frame<f32>>> {
        let oldest = match self.freshness {
            Freshness::Exact => {
                let frame = recv_at(&self.sub, due)?;
                self.current = Some(due);
                return Ok(Some(frame));
            }
            Freshness::AtMostStale(s) => Some(due.saturating_sub(s)),
            Freshness::Newest => None,
        };
        let mut newest = None;
        while let Some(frame) = self.sub.try_recv()? {
            newest = Some(frame);
        }
        let fresh = |iteration: Option<u64>| match (iteration, oldest) {
            (_, None) => true,
            (Some(i), Some(oldest)) => i >= oldest,
            (None, Some(_)) => false,
        };
        let mut have = newest.as_ref().map(|f| f.header().iteration).or(self.current);
        while !fresh(have) {
            let frame = self.sub.recv()?;
            have = Some(frame.header().iteration);
            newest = Some(frame);
        }
        if let Some(frame) = &newest {
            self.current = Some(frame.header().iteration);
        }
        Ok(newest)
    }

    /// How many iterations older than `due` the snapshot in use is.
    pub fn staleness(&self, due: u64) -> u64 {
        self.current.map_or(0, |c| due.saturating_sub(c))
    }
}

/// The `real` channel of a consumer, gathering one frame per actor an iteration. Each actor
/// publishes on a service of its own, so the consumer takes the actors' frames in id order
/// and an actor that runs ahead waits once its service's buffer is full: it can be no more
/// than that many iterations ahead of the slowest consumer, and no frame is held here.
pub struct RealIntake {
    /// Per actor, in id order.
    subs: Vec<FrameSubscriber<f32>>,
    merged: RealBatch,
}

impl RealIntake {
    /// Subscribes to the `real` services of `actors` actors, for a task of these dimensions.
    ///
    /// # Errors
    /// If a subscriber cannot be made.
    pub fn new(
        endpoint: &Endpoint,
        actors: usize,
        obs_dim: usize,
        act_dim: usize,
    ) -> Result<Self, IpcError> {
        let subs = (0..actors as u32)
            .map(|actor| endpoint.subscriber_of(Channel::Real, actor))
            .collect::<Result<_, _>>()?;
        Ok(Self { subs, merged: RealBatch::new(obs_dim, act_dim) })
    }

    /// Connects to the actors' publishers.
    ///
    /// # Errors
    /// If a connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        self.subs.iter().try_for_each(FrameSubscriber::connect)
    }

    /// Every actor's rows of `iteration`, in actor-id order.
    ///
    /// # Errors
    /// If an actor's frame does not arrive in time, belongs to another iteration or actor, or
    /// holds rows of another task.
    pub fn receive(&mut self, iteration: u64) -> anyhow::Result<&RealBatch> {
        self.merged.clear();
        for (actor, sub) in self.subs.iter().enumerate() {
            let frame = recv_at(sub, iteration)?;
            let h = *frame.header();
            if h.producer as usize != actor {
                anyhow::bail!(
                    "{}: a frame of actor {} on actor {actor}'s service",
                    sub.service(),
                    h.producer
                );
            }
            self.merged.extend_from_table(frame.payload(), h.width as usize)?;
        }
        Ok(&self.merged)
    }
}
