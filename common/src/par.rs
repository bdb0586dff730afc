//! [`join`]: two closures at once, the first on a helper thread that spins for work.
//!
//! A SAC update hands work to a second core about thirty times in 3–5 ms (its twin critics,
//! the column halves of its products). Rayon's workers fall asleep between such hand-offs and
//! take tens of microseconds to wake; measured, an update with every product split over
//! rayon's two threads was *slower* than one thread. The helper here spins on an atomic for a
//! while after each job (then parks), so a hand-off inside an update costs well under a
//! microsecond. It is one process-wide thread: a second caller while it is busy, or a call
//! from the helper itself, runs both closures on the calling thread — same results, since
//! every caller of `join` combines the two results in a fixed order.
//!
//! With one CPU to run on (an affinity mask or a container's quota:
//! [`thread::available_parallelism`]) there is no helper, and `join` runs both closures in
//! turn. Two spinning threads on one CPU take turns at scheduler time slices instead of
//! microseconds: pinned to one core, the explore rollouts with two threads took 1.5 s a call
//! against 12 ms with one.

use std::cell::Cell;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicPtr, AtomicU8, Ordering};
use std::sync::{Mutex, OnceLock};
use std::thread::{self, Thread};
use std::time::{Duration, Instant};

/// How long the helper spins for the next job before it parks.
const SPIN: Duration = Duration::from_millis(5);

const IDLE: u8 = 0;
const POSTED: u8 = 1;
const DONE: u8 = 2;

/// A job the caller keeps alive on its stack until the helper reports it done.
type Job<'a> = dyn FnMut() + Send + 'a;

struct Helper {
    /// The posted job (a `*mut &mut Job` erased to `()`), valid while `state` is `POSTED`.
    job: AtomicPtr<()>,
    state: AtomicU8,
    thread: Thread,
    /// Held by the one caller using the helper.
    busy: Mutex<()>,
}

thread_local! {
    /// Set on the helper thread: its own calls to `join` run inline.
    static ON_HELPER: Cell<bool> = const { Cell::new(false) };
}

/// The CPUs this process may run on (1 when the system cannot tell).
fn cpus() -> usize {
    thread::available_parallelism().map_or(1, |n| n.get())
}

fn helper() -> Option<&'static Helper> {
    static HELPER: OnceLock<Option<&'static Helper>> = OnceLock::new();
    *HELPER.get_or_init(|| {
        if cpus() < 2 {
            return None;
        }
        let (tx, rx) = std::sync::mpsc::channel::<&'static Helper>();
        let spawned = thread::Builder::new().name("rewsac-helper".into()).spawn(move || {
            ON_HELPER.with(|h| h.set(true));
            let Ok(me) = rx.recv() else { return };
            serve(me);
        });
        let thread = spawned.ok()?.thread().clone();
        let me: &'static Helper = Box::leak(Box::new(Helper {
            job: AtomicPtr::new(std::ptr::null_mut()),
            state: AtomicU8::new(IDLE),
            thread,
            busy: Mutex::new(()),
        }));
        tx.send(me).ok()?;
        Some(me)
    })
}

/// The helper's loop: spin for a posted job, park when none comes for [`SPIN`].
fn serve(me: &Helper) {
    loop {
        let since = Instant::now();
        while me.state.load(Ordering::Acquire) != POSTED {
            if since.elapsed() > SPIN {
                thread::park_timeout(Duration::from_millis(100));
            } else {
                std::hint::spin_loop();
            }
        }
        let job = me.job.load(Ordering::Acquire) as *mut &mut Job<'_>;
        // SAFETY: the caller posted a live `&mut Job` and waits (without touching it) until
        // DONE; a panic inside is caught by the job itself (see `join`).
        unsafe { (*job)() };
        me.state.store(DONE, Ordering::Release);
    }
}

/// Whether [`join`] can run its first closure on a second thread: false with one CPU to run
/// on, where splitting work in two only adds the cost of the split.
pub fn has_helper() -> bool {
    helper().is_some()
}

/// Runs `a` and `b` at the same time — `a` on the helper thread when it is free — and
/// returns both results. A panic in either is resumed on the caller after both finished.
pub fn join<RA: Send, RB>(a: impl FnOnce() -> RA + Send, b: impl FnOnce() -> RB) -> (RA, RB) {
    let inline = ON_HELPER.with(|h| h.get());
    let Some(helper) = helper().filter(|_| !inline) else { return (a(), b()) };
    let Ok(guard) = helper.busy.try_lock() else { return (a(), b()) };

    let mut a = Some(a);
    let mut out: Option<thread::Result<RA>> = None;
    let mut run_a = || {
        if let Some(a) = a.take() {
            out = Some(catch_unwind(AssertUnwindSafe(a)));
        }
    };
    let mut job: &mut Job<'_> = &mut run_a;
    helper.job.store(&mut job as *mut &mut Job<'_> as *mut (), Ordering::Release);
    helper.state.store(POSTED, Ordering::Release);
    helper.thread.unpark();
    let rb = catch_unwind(AssertUnwindSafe(b));
    while helper.state.load(Ordering::Acquire) != DONE {
        std::hint::spin_loop();
    }
    helper.state.store(IDLE, Ordering::Release);
    // Released before any panic resumes, so a panic does not poison the helper for later calls.
    drop(guard);
    match (out, rb) {
        (Some(Ok(ra)), Ok(rb)) => (ra, rb),
        (Some(Err(panic)), _) | (_, Err(panic)) => resume_unwind(panic),
        (None, _) => unreachable!("the helper ran the job before reporting it done"),
    }
}

#[cfg(test)]
mod tests {
    use super::{cpus, join};

    #[test]
    fn both_results_come_back_in_order() {
        for i in 0..1000u64 {
            let (a, b) = join(|| i * 2, || i * 3);
            assert_eq!((a, b), (2 * i, 3 * i));
        }
    }

    #[test]
    fn nested_and_concurrent_calls_run_inline() {
        let (a, b) = join(|| join(|| 1, || 2), || join(|| 3, || 4));
        assert_eq!((a, b), ((1, 2), (3, 4)));
        let threads: Vec<_> = (0..4)
            .map(|t| std::thread::spawn(move || (0..200).map(|i| join(|| i, || t).0).sum::<i32>()))
            .collect();
        for t in threads {
            assert_eq!(t.join().ok(), Some((0..200).sum()));
        }
    }

    #[test]
    fn a_panic_reaches_the_caller_and_the_helper_survives() {
        let caught = std::panic::catch_unwind(|| join(|| panic!("in the helper"), || 1));
        assert!(caught.is_err());
        // The helper still takes work: `a` runs on another thread (once it is free: other
        // tests share it). With one CPU there is no helper (see `tests/par_one_cpu.rs`).
        if cpus() >= 2 {
            let caller = std::thread::current().id();
            assert!((0..100_000).any(|_| join(|| std::thread::current().id(), || ()).0 != caller));
        }
    }
}
