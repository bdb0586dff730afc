//! Splitting a product's columns over two threads ([`with_gemm_threads`]), bit-identical to
//! one thread.

use super::*;

thread_local! {
    /// Threads the products of this thread may use ([`with_gemm_threads`]); 1 by default.
    pub(super) static THREADS: std::cell::Cell<usize> = const { std::cell::Cell::new(1) };
}

/// The threads this thread's products may use now (see [`with_gemm_threads`]).
pub(crate) fn gemm_threads() -> usize {
    THREADS.with(|t| t.get())
}

/// Products smaller than this many multiply–adds stay on one thread (waking another costs
/// more than it saves).
pub(super) const PARALLEL_MIN_MACS: usize = 1 << 17;

/// Runs `f` with this thread's GEMMs split over `threads` threads (1 or 2: the columns of
/// `C` are cut in two and the first half runs on [`crate::par`]'s helper). Each column is
/// computed by the same arithmetic either way, so results are bit-identical to one thread.
pub fn with_gemm_threads<R>(threads: usize, f: impl FnOnce() -> R) -> R {
    /// Restores the previous setting, also when `f` unwinds.
    struct Restore(usize);
    impl Drop for Restore {
        fn drop(&mut self) {
            THREADS.with(|t| t.set(self.0));
        }
    }
    // Split products are bit for bit the whole ones, so one CPU may just as well not split.
    let threads = if threads >= 2 && crate::par::has_helper() { 2 } else { 1 };
    let _restore = Restore(THREADS.with(|t| t.replace(threads)));
    f()
}

/// A product's operands as a value a second thread may take (raw pointers are not `Send`).
pub(super) struct Job<T> {
    pub(super) m: usize,
    pub(super) k: usize,
    pub(super) n: usize,
    pub(super) alpha: T,
    pub(super) a: Operand<T>,
    pub(super) b: Operand<T>,
    pub(super) out: Epilogue<T>,
    pub(super) c: *mut T,
    pub(super) csc: usize,
}

// SAFETY: a job is only sent to a thread that runs it while the sender waits (par::join),
// on columns of `C` no other thread touches.
unsafe impl<T: Send> Send for Job<T> {}

impl<T: Scalar> Job<T> {
    /// Columns `from..from + n` of this product.
    ///
    /// # Safety
    /// `from + n ≤ self.n`.
    pub(super) unsafe fn columns(&self, from: usize, n: usize) -> Self {
        // SAFETY: the columns lie inside B and C (caller's contract).
        unsafe {
            Job {
                b: Operand { ptr: self.b.ptr.offset(from as isize * self.b.cs), ..self.b },
                out: self.out.at(0, from * self.csc),
                c: self.c.add(from * self.csc),
                n,
                ..*self
            }
        }
    }

    /// Runs the product with `K` on this thread's packing buffers.
    ///
    /// # Safety
    /// As [`gemm_f32`].
    pub(super) unsafe fn run<K: MicroKernel<T>>(
        self,
        buffers: &'static std::thread::LocalKey<RefCell<PackBuffers<T>>>,
    ) {
        buffers.with(|buf| {
            // SAFETY: forwarded.
            unsafe { blocked::<T, K>(self, &mut buf.borrow_mut()) }
        })
    }

    /// Runs the product, its columns split over two threads when [`with_gemm_threads`] asks
    /// for it and the product is large enough.
    ///
    /// # Safety
    /// As [`gemm_f32`].
    pub(super) unsafe fn dispatch<K: MicroKernel<T>>(
        self,
        buffers: &'static std::thread::LocalKey<RefCell<PackBuffers<T>>>,
    ) {
        let split = gemm_threads() > 1
            && self.n >= 2 * K::NR
            && self.m * self.k * self.n >= PARALLEL_MIN_MACS;
        if !split {
            // SAFETY: forwarded.
            return unsafe { self.run::<K>(buffers) };
        }
        // The first half a whole number of column panels, so both halves pack full panels.
        let half = (self.n / 2).div_ceil(K::NR) * K::NR;
        // SAFETY: both halves lie inside the product; they write disjoint columns of C.
        let (left, right) = unsafe { (self.columns(0, half), self.columns(half, self.n - half)) };
        crate::par::join(
            // SAFETY: forwarded (each half is a valid product of its own).
            || unsafe { left.run::<K>(buffers) },
            || unsafe { right.run::<K>(buffers) },
        );
    }
}
