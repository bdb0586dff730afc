//! Blocked matrix multiplication with packing buffers that live for the thread, so a
//! steady-state product allocates nothing (matrixmultiply and the `gemm` crate allocate their
//! packing buffers on every call).
//!
//! The structure is the BLIS/GotoBLAS one: `C = α · A · B + β · C (+ bias)` is cut into
//! `KC`-deep slabs of `B` packed into `NR`-wide column panels and `MC × KC` blocks of `A` packed
//! into `MR`-tall row panels (zero-padded at the edges), and a register-blocked micro-kernel
//! multiplies one `A` panel by one `B` panel into an `MR × NR` tile of `C`; the first slab
//! applies `β` and the row bias in the kernel's store, later slabs accumulate, and the last one
//! applies a [`Pointwise`] step (a layer's activation, or its derivative) before the store. For
//! f32 on AVX-512 the micro-kernel is 32 × 12 (24 zmm accumulators, two vector loads of `A` and
//! twelve broadcasts of `B` per step), with a 16 × 12 variant for the last ≤ 16 rows of a block.
//! For f64 on AVX-512 it is 16 × 12 (8-lane registers) with an 8 × 12 tail variant (both in
//! `avx512`). CPUs with AVX2 and FMA but no AVX-512 run the f32 products on the 16 × 6
//! kernel of `avx2`, whose arithmetic per element is the AVX-512 kernel's. Other CPUs, and
//! f64 without AVX-512, use a portable 8 × 4 kernel that the compiler vectorises.

use std::cell::RefCell;

use super::Scalar;
use super::activation::Activation;
use super::optim::AdamStep;

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(super) mod avx512;
mod dispatch;
mod epilogue;
mod pack;
mod portable;
#[cfg(test)]
mod tests;
mod threads;

pub use dispatch::gemm_kernel;
use dispatch::*;
pub(crate) use dispatch::{gemm_f32, gemm_f64};
pub(crate) use epilogue::update;
pub use epilogue::{AdamTile, Epilogue, Pointwise};
use pack::*;
pub(crate) use portable::Portable;
pub(crate) use threads::gemm_threads;
pub use threads::with_gemm_threads;
use threads::*;

/// Depth of a packed slab (`k` per pass).
const KC: usize = 256;
/// The deepest product whose store sees each element of `C` once: up to this `k` there is a
/// single slab, so a pointwise step may read its operand from `C` itself (an in-place slope).
pub(crate) const SINGLE_PASS_DEPTH: usize = KC;
/// Rows of `A` packed per block.
const MC: usize = 192;
/// Columns of `B` packed per slab.
const NC: usize = 3072;

/// Strided read-only operand: element `(i, j)` at `ptr[i·rs + j·cs]`.
#[derive(Clone, Copy)]
pub(crate) struct Operand<T> {
    pub(crate) ptr: *const T,
    pub(crate) rs: isize,
    pub(crate) cs: isize,
}

/// A register-blocked micro-kernel: `C[0..rows, 0..cols] = α · Ā · B̄` combined with `C` as
/// its [`Epilogue`] says, for one packed `A` panel (`kc × MR`, step-major) and one packed `B`
/// panel (`kc × NR`, step-major).
pub(crate) trait MicroKernel<T: Scalar> {
    const MR: usize;
    const NR: usize;
    /// Panel height for the last rows of a block (`MR` unless a narrower kernel exists).
    const MR_TAIL: usize = Self::MR;
    /// # Safety
    /// `a` holds `kc · MR` and `b` holds `kc · NR` values; `c` addresses a column-major tile
    /// with column stride `csc` of at least `rows × cols` (≤ `MR × NR`).
    unsafe fn run(
        kc: usize,
        alpha: T,
        a: *const T,
        b: *const T,
        out: Epilogue<T>,
        c: *mut T,
        csc: usize,
        rows: usize,
        cols: usize,
    );
    /// The kernel for a tail panel `MR_TAIL` tall (`rows ≤ MR_TAIL`).
    ///
    /// # Safety
    /// As [`MicroKernel::run`], with `a` holding `kc · MR_TAIL` values.
    unsafe fn run_tail(
        kc: usize,
        alpha: T,
        a: *const T,
        b: *const T,
        out: Epilogue<T>,
        c: *mut T,
        csc: usize,
        rows: usize,
        cols: usize,
    ) {
        // SAFETY: forwarded; without a narrower kernel the tail panel is MR tall.
        unsafe { Self::run(kc, alpha, a, b, out, c, csc, rows, cols) }
    }
}

/// The blocked product of `job` on one thread with its packing buffers `buf`.
///
/// # Safety
/// As [`gemm_f32`].
unsafe fn blocked<T: Scalar, K: MicroKernel<T>>(job: Job<T>, buf: &mut PackBuffers<T>) {
    let Job { m, k, n, alpha, a, b, out, c, csc } = job;
    // SAFETY (whole body): every index below stays inside the shapes the caller vouched for.
    unsafe {
        if k == 0 || alpha == T::zero() {
            for j in 0..n {
                for i in 0..m {
                    update(c, i + j * csc, T::zero(), T::zero(), out, i);
                }
            }
            return;
        }
        let (mr, nr) = (K::MR, K::NR);
        for jc in (0..n).step_by(NC) {
            let nc = NC.min(n - jc);
            let b_panels = nc.div_ceil(nr);
            for pc in (0..k).step_by(KC) {
                let kc = KC.min(k - pc);
                // The first slab applies β and the bias, later slabs accumulate onto it, and the
                // last one ends with the pointwise step.
                let here = Epilogue {
                    beta: if pc == 0 { out.beta } else { T::one() },
                    bias: if pc == 0 { out.bias } else { std::ptr::null() },
                    pointwise: if pc + kc == k { out.pointwise } else { Pointwise::None },
                };
                let b_len = b_panels * nr * kc;
                if buf.b.len() < b_len {
                    buf.b.resize(b_len, T::zero());
                }
                pack_width(nr, &mut buf.b[..b_len], b, pc, jc, kc, nc, false);
                for ic in (0..m).step_by(MC) {
                    let mc = MC.min(m - ic);
                    let (full, rest) = (mc / mr, mc % mr);
                    // The last rows go into one narrower panel when they fit in one.
                    let tail_w = match rest {
                        0 => 0,
                        r if r <= K::MR_TAIL => K::MR_TAIL,
                        _ => mr,
                    };
                    let (a_full, a_len) = (full * mr * kc, (full * mr + tail_w) * kc);
                    if buf.a.len() < a_len {
                        buf.a.resize(a_len, T::zero());
                    }
                    pack_width(mr, &mut buf.a[..a_full], a, ic, pc, kc, full * mr, true);
                    if rest > 0 {
                        pack_width(
                            tail_w,
                            &mut buf.a[a_full..a_len],
                            a,
                            ic + full * mr,
                            pc,
                            kc,
                            rest,
                            true,
                        );
                    }
                    for jp in 0..b_panels {
                        let cols = nr.min(nc - jp * nr);
                        let bp = buf.b.as_ptr().add(jp * nr * kc);
                        let col0 = (jc + jp * nr) * csc;
                        for ip in 0..full {
                            let ap = buf.a.as_ptr().add(ip * mr * kc);
                            K::run(
                                kc,
                                alpha,
                                ap,
                                bp,
                                here.at(ic + ip * mr, ic + ip * mr + col0),
                                c.add(ic + ip * mr + col0),
                                csc,
                                mr,
                                cols,
                            );
                        }
                        if rest > 0 {
                            let (ap, tile) =
                                (buf.a.as_ptr().add(a_full), c.add(ic + full * mr + col0));
                            let out = here.at(ic + full * mr, ic + full * mr + col0);
                            if tail_w == mr {
                                K::run(kc, alpha, ap, bp, out, tile, csc, rest, cols);
                            } else {
                                K::run_tail(kc, alpha, ap, bp, out, tile, csc, rest, cols);
                            }
                        }
                    }
                }
            }
        }
    }
}
