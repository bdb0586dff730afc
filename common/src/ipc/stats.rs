//! Where a process's time in the transport goes, summed over all its ports: sending
//! (header, checksum, copy into shared memory, delivery, wake-up), receiving (checks and
//! checksum of arrived frames), and waiting blocked for a frame. The first two are the
//! transport's cost; waiting is the pipeline's stall.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

static SEND_NS: AtomicU64 = AtomicU64::new(0);
static RECEIVE_NS: AtomicU64 = AtomicU64::new(0);
static WAIT_NS: AtomicU64 = AtomicU64::new(0);

/// The totals so far, in seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IpcTimes {
    /// In `send`.
    pub send_s: f64,
    /// In receiving, without the waits.
    pub receive_s: f64,
    /// Blocked, waiting for a frame.
    pub wait_s: f64,
}

/// This process's totals so far.
pub fn ipc_times() -> IpcTimes {
    let s = |a: &AtomicU64| Duration::from_nanos(a.load(Ordering::Relaxed)).as_secs_f64();
    IpcTimes { send_s: s(&SEND_NS), receive_s: s(&RECEIVE_NS), wait_s: s(&WAIT_NS) }
}

/// What a timed span counts as.
#[derive(Clone, Copy)]
pub(super) enum Span {
    Send,
    Receive,
    Wait,
}

/// Adds the time since `since` to `span`'s total.
pub(super) fn add(span: Span, since: Instant) {
    let total = match span {
        Span::Send => &SEND_NS,
        Span::Receive => &RECEIVE_NS,
        Span::Wait => &WAIT_NS,
    };
    total.fetch_add(since.elapsed().as_nanos() as u64, Ordering::Relaxed);
}
