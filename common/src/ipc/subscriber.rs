//! The receiving side of a channel: blocks on the channel's event (no busy polling) until a
//! frame arrives, the deadline passes or the process is told to stop, and hands out frames
//! only after checking their header against their payload.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use super::channel::Channel;
use super::endpoint::{Element, EventFactory, PubSubFactory};
use super::error::IpcError;
use super::frame::FrameHeader;
use super::stats::{self, Span};

/// How often a waiting subscriber looks at its stop flag.
const STOP_POLL: Duration = Duration::from_millis(50);

/// A received frame: a zero-copy view of the shared-memory sample, released when dropped.
pub struct Frame<T: Element> {
    sample: Sample<ipc::Service, [T], FrameHeader>,
}

impl<T: Element> Frame<T> {
    /// The frame's header.
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// The payload, in place in shared memory.
    pub fn payload(&self) -> &[T] {
        self.sample.payload()
    }

    /// Row `i` of the payload.
    pub fn row(&self, i: usize) -> &[T] {
        let width = self.header().width as usize;
        &self.payload()[i * width..(i + 1) * width]
    }
}

/// A subscriber of frames on one channel.
pub struct FrameSubscriber<T: Element> {
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [T], FrameHeader>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    service: String,
    kind: u32,
    run: u64,
    deadline: Duration,
    stop: Arc<AtomicBool>,
}

impl<T: Element> FrameSubscriber<T> {
    pub(super) fn new(
        pubsub: &PubSubFactory<T>,
        event: &EventFactory,
        service: String,
        channel: Channel,
        run: u64,
        deadline: Duration,
        stop: Arc<AtomicBool>,
    ) -> Result<Self, IpcError> {
        let subscriber = pubsub
            .subscriber_builder()
            .create()
            .map_err(|e| IpcError::iceoryx(&service, "create a subscriber", e))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| IpcError::iceoryx(&service, "create a listener", e))?;
        Ok(Self { subscriber, listener, service, kind: channel.kind() as u32, run, deadline, stop })
    }

    /// The service's name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Connects to every publisher that exists now: a frame sent before this may be lost
    /// once the buffer is full.
    ///
    /// # Errors
    /// If a connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.subscriber
            .update_connections()
            .map_err(|e| IpcError::iceoryx(&self.service, "connect", e))
    }

    /// The next frame, if one is waiting.
    ///
    /// # Errors
    /// If the frame is malformed or corrupted, or iceoryx2 fails.
    pub fn try_recv(&self) -> Result<Option<Frame<T>>, IpcError> {
        let started = Instant::now();
        let received = self.try_recv_untimed();
        stats::add(Span::Receive, started);
        received
    }

    fn try_recv_untimed(&self) -> Result<Option<Frame<T>>, IpcError> {
        let sample = self
            .subscriber
            .receive()
            .map_err(|e| IpcError::iceoryx(&self.service, "receive", e))?;
        sample.map(|sample| self.check(Frame { sample })).transpose()
    }

    /// The next frame, waiting for it up to the topology's deadline.
    ///
    /// # Errors
    /// [`IpcError::Timeout`] if none arrives in time, [`IpcError::Stopped`] if the process is
    /// told to stop meanwhile; and those of [`FrameSubscriber::try_recv`].
    pub fn recv(&self) -> Result<Frame<T>, IpcError> {
        self.recv_within(self.deadline)
    }

    /// The next frame, waiting for it up to `wait`.
    ///
    /// # Errors
    /// As [`FrameSubscriber::recv`].
    pub fn recv_within(&self, wait: Duration) -> Result<Frame<T>, IpcError> {
        let until = Instant::now() + wait;
        loop {
            if let Some(frame) = self.try_recv()? {
                return Ok(frame);
            }
            if self.stop.load(Ordering::Relaxed) {
                return Err(IpcError::Stopped { service: self.service.clone() });
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(IpcError::Timeout { service: self.service.clone(), waited: wait });
            }
            // A notification sent after `try_recv` found nothing is latched by the listener,
            // so this wait cannot miss it.
            let waiting = Instant::now();
            let woken = self.listener.timed_wait(|_| {}, left.min(STOP_POLL));
            stats::add(Span::Wait, waiting);
            woken.map_err(|e| IpcError::iceoryx(&self.service, "wait for a notification", e))?;
        }
    }

    /// Refuses a frame whose header does not match its channel, run or payload.
    fn check(&self, frame: Frame<T>) -> Result<Frame<T>, IpcError> {
        let h = *frame.header();
        let len = frame.payload().len() as u64;
        let reason = if h.kind != self.kind {
            Some(format!("kind {} on a channel of kind {}", h.kind, self.kind))
        } else if h.run != self.run {
            Some(format!("run tag {:#x}, this run's is {:#x}", h.run, self.run))
        } else if h.rows.checked_mul(h.width) != Some(len) {
            Some(format!("{} rows of {} for a payload of {len}", h.rows, h.width))
        } else {
            None
        };
        if let Some(reason) = reason {
            return Err(IpcError::Malformed { service: self.service.clone(), reason });
        }
        let computed = T::checksum(frame.payload());
        if computed != h.checksum {
            return Err(IpcError::Corrupted {
                service: self.service.clone(),
                found: h.checksum,
                computed,
            });
        }
        Ok(frame)
    }
}
