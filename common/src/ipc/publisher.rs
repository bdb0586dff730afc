//! The sending side of a channel: a frame's header and payload into shared memory, then a
//! wake-up of the subscribers' listeners.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;

use super::channel::Channel;
use super::endpoint::{Element, EventFactory, PubSubFactory};
use super::error::IpcError;
use super::frame::FrameHeader;
use super::stats::{self, Span};

/// `blocked_since` when no delivery of the current `send` has found a buffer full.
const NOT_BLOCKED: u64 = u64::MAX;

/// Where a frame belongs in the run: everything of its header but what [`FramePublisher`]
/// fills in itself (kind, producer, run, checksum).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stamp {
    /// The version of the data or parameters.
    pub version: u64,
    /// The iteration of Algorithm 1.
    pub iteration: u64,
    /// Rows of the payload (1 for a parameter vector).
    pub rows: u64,
}

/// A publisher of frames on one channel.
pub struct FramePublisher<T: Element> {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [T], FrameHeader>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    service: String,
    kind: u32,
    run: u64,
    producer: u32,
    max_len: usize,
    /// The clock `blocked_since` counts on.
    created: Instant,
    /// Nanoseconds after `created` at which the current `send` first found a subscriber's
    /// buffer full (set by the backpressure handler), or `NOT_BLOCKED`.
    blocked_since: Arc<AtomicU64>,
}

impl<T: Element> FramePublisher<T> {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        pubsub: &PubSubFactory<T>,
        event: &EventFactory,
        service: String,
        channel: Channel,
        run: u64,
        producer: u32,
        max_len: usize,
        deadline: Duration,
    ) -> Result<Self, IpcError> {
        // A subscriber that stops taking frames (dead, or hung) must not block this process
        // forever: after `deadline` its frame is dropped and `send` fails. The handler also
        // notes when the block began, so that `send` can tell the stall from its own cost.
        let created = Instant::now();
        let blocked_since = Arc::new(AtomicU64::new(NOT_BLOCKED));
        let since = Arc::clone(&blocked_since);
        let backpressure = move |info: &BackpressureInfo| {
            if info.retries == 0 {
                let began = created.elapsed().saturating_sub(info.elapsed_time);
                since.fetch_min(began.as_nanos() as u64, Ordering::Relaxed);
            }
            if info.elapsed_time > deadline {
                BackpressureAction::DiscardDataAndFail
            } else {
                BackpressureAction::Retry
            }
        };
        let publisher = pubsub
            .publisher_builder()
            .initial_max_slice_len(max_len.max(1))
            .allocation_strategy(AllocationStrategy::Static)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(backpressure)
            .create()
            .map_err(|e| IpcError::iceoryx(&service, "create a publisher", e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::iceoryx(&service, "create a notifier", e))?;
        let kind = channel.kind() as u32;
        Ok(Self {
            publisher,
            notifier,
            service,
            kind,
            run,
            producer,
            max_len,
            created,
            blocked_since,
        })
    }

    /// The service's name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Connects to every subscriber that exists now (and hands a late one the history).
    ///
    /// # Errors
    /// If a connection cannot be made.
    pub fn connect(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| IpcError::iceoryx(&self.service, "connect", e))?;
        self.notifier
            .update_connections()
            .map_err(|e| IpcError::iceoryx(&self.service, "connect", e))
    }

    /// Publishes `payload` (`stamp.rows` rows of equal width) and wakes the subscribers.
    ///
    /// # Errors
    /// If the payload is longer than the publisher's maximum, its length is not a multiple of
    /// `stamp.rows`, or a subscriber has not taken a frame within the deadline.
    pub fn send(&self, stamp: Stamp, payload: &[T]) -> Result<(), IpcError> {
        let started = Instant::now();
        self.blocked_since.store(NOT_BLOCKED, Ordering::Relaxed);
        let sent = self.send_untimed(stamp, payload);
        // Measured after the wake-up, which a blocked send thus books as blocked: a
        // notification's microseconds against a block of milliseconds.
        let blocked = self.blocked_time();
        stats::add_duration(Span::Send, started.elapsed().saturating_sub(blocked));
        stats::add_duration(Span::Blocked, blocked);
        sent
    }

    /// How long the `send` just made was blocked on full subscriber buffers.
    fn blocked_time(&self) -> Duration {
        match self.blocked_since.load(Ordering::Relaxed) {
            NOT_BLOCKED => Duration::ZERO,
            since => self.created.elapsed().saturating_sub(Duration::from_nanos(since)),
        }
    }

    fn send_untimed(&self, stamp: Stamp, payload: &[T]) -> Result<(), IpcError> {
        if payload.len() > self.max_len {
            return Err(IpcError::TooLong {
                service: self.service.clone(),
                len: payload.len(),
                max: self.max_len,
            });
        }
        let rows = stamp.rows.max(1);
        let len = payload.len() as u64;
        if !len.is_multiple_of(rows) {
            return Err(IpcError::Malformed {
                service: self.service.clone(),
                reason: format!("a payload of {len} elements cannot hold {rows} equal rows"),
            });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(payload.len())
            .map_err(|e| IpcError::iceoryx(&self.service, "loan a sample", e))?;
        *sample.user_header_mut() = FrameHeader {
            kind: self.kind,
            producer: self.producer,
            run: self.run,
            version: stamp.version,
            iteration: stamp.iteration,
            rows,
            width: len / rows,
            checksum: T::checksum(payload),
            reserved: 0,
        };
        sample.write_from_slice(payload).send().map_err(|e| {
            IpcError::iceoryx(
                &self.service,
                "deliver a frame (a subscriber stopped taking them)",
                e,
            )
        })?;
        self.notifier
            .notify()
            .map_err(|e| IpcError::iceoryx(&self.service, "notify the subscribers", e))?;
        Ok(())
    }
}
