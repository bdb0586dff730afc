//! Where a process's time in the transport goes, summed over all its ports: sending
//! (header, checksum, copy into shared memory, delivery, wake-up), receiving (checks and
//! checksum of arrived frames), waiting blocked for a frame, and blocked in `send` until a
//! subscriber's full buffer has room. The first two are the transport's cost; the waits are
//! the pipeline's stalls.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

static SEND_NS: AtomicU64 = AtomicU64::new(0);
static RECEIVE_NS: AtomicU64 = AtomicU64::new(0);
static WAIT_NS: AtomicU64 = AtomicU64::new(0);
static BLOCKED_NS: AtomicU64 = AtomicU64::new(0);

/// The totals so far, in seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IpcTimes {
    /// In `send`, without the time blocked on a full subscriber buffer.
    pub send_s: f64,
    /// In receiving, without the waits.
    pub receive_s: f64,
    /// Blocked, waiting for a frame.
    pub wait_s: f64,
    /// Blocked in `send`, from finding a subscriber's buffer full until the frame was
    /// delivered (or given up at the deadline): backpressure, a stall like `wait_s`.
    pub blocked_s: f64,
}

/// This process's totals so far.
pub fn ipc_times() -> IpcTimes {
    let s = |a: &AtomicU64| Duration::from_nanos(a.load(Ordering::Relaxed)).as_secs_f64();
    IpcTimes {
        send_s: s(&SEND_NS),
        receive_s: s(&RECEIVE_NS),
        wait_s: s(&WAIT_NS),
        blocked_s: s(&BLOCKED_NS),
    }
}

/// What a timed span counts as.
#[derive(Clone, Copy)]
pub(super) enum Span {
    Send,
    Receive,
    Wait,
    Blocked,
}

/// Adds the time since `since` to `span`'s total.
pub(super) fn add(span: Span, since: Instant) {
    add_duration(span, since.elapsed());
}

/// Adds `duration` to `span`'s total.
pub(super) fn add_duration(span: Span, duration: Duration) {
    let total = match span {
        Span::Send => &SEND_NS,
        Span::Receive => &RECEIVE_NS,
        Span::Wait => &WAIT_NS,
        Span::Blocked => &BLOCKED_NS,
    };
    total.fetch_add(duration.as_nanos() as u64, Ordering::Relaxed);
}
