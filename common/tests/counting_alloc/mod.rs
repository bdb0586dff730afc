//! A counting global allocator for the tests that check a hot path allocates nothing: it
//! tallies this thread's allocations, and those of all threads.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// Allocations of every thread of the process.
static ALL_THREADS: AtomicUsize = AtomicUsize::new(0);

fn count() {
    ALLOCATIONS.with(|a| a.set(a.get() + 1));
    ALL_THREADS.fetch_add(1, Ordering::Relaxed);
}

// SAFETY: forwards to the system allocator; the counter is a const-initialised thread local.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// How much `count` grows over two calls of `f` after a warm-up call (which sizes the buffers).
fn growth_during(f: &mut dyn FnMut(), count: fn() -> usize) -> usize {
    f();
    let before = count();
    f();
    f();
    count() - before
}

/// Allocations of two calls of `f` after a warm-up call (which sizes the buffers).
#[allow(dead_code)] // each test binary compiles this module and uses one of the two counts
pub fn allocations_during(f: &mut dyn FnMut()) -> usize {
    growth_during(f, || ALLOCATIONS.with(|a| a.get()))
}

/// [`allocations_during`] on every thread of the process, for work `f` hands to other
/// threads. Exact only in a test binary that runs one test at a time: the others' threads
/// count too.
#[allow(dead_code)]
pub fn allocations_on_all_threads_during(f: &mut dyn FnMut()) -> usize {
    growth_during(f, || ALL_THREADS.load(Ordering::SeqCst))
}
