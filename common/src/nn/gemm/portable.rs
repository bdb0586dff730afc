//! The portable micro-kernel, 8 × 4, which the compiler vectorises: other CPUs, and f64
//! without AVX-512.

use super::*;

/// The portable kernel.
pub(crate) struct Portable;

impl<T: Scalar> MicroKernel<T> for Portable {
    const MR: usize = 8;
    const NR: usize = 4;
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
    ) {
        let mut acc = [[T::zero(); 8]; 4];
        for p in 0..kc {
            // SAFETY: p < kc, so the panel reads are in bounds (caller's contract).
            let (ap, bp) = unsafe {
                (
                    std::slice::from_raw_parts(a.add(p * 8), 8),
                    std::slice::from_raw_parts(b.add(p * 4), 4),
                )
            };
            for j in 0..4 {
                for i in 0..8 {
                    acc[j][i] += ap[i] * bp[j];
                }
            }
        }
        for (j, col) in acc.iter().enumerate().take(cols) {
            for (i, &v) in col.iter().enumerate().take(rows) {
                // SAFETY: i < rows, j < cols: inside the tile (and the bias rows).
                unsafe { update(c, i + j * csc, v, alpha, out, i) };
            }
        }
    }
}
