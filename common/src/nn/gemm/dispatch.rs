//! Which micro-kernel runs: the widest this CPU supports, decided once per product.

use super::*;

/// The f32 kernel family this CPU runs: one decision for the products, the transposing pack
/// and the name runs record.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum F32Kernel {
    Avx512,
    Avx2,
    Portable,
}

impl F32Kernel {
    /// The widest kernel this CPU supports (feature detection is cached by `std`).
    pub(super) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if avx2::available() {
                return Self::Avx2;
            }
        }
        Self::Portable
    }
}

/// The f32 micro-kernel this CPU runs: `"avx512"` or `"avx2"` (the same bits for products,
/// ReLU layers and Adam; the reciprocal of SiLU, tanh and sigmoid differs in the last bit), or
/// `"portable"` (other rounding throughout). Runs record it, since it decides which machines
/// reproduce them bit for bit.
pub fn gemm_kernel() -> &'static str {
    match F32Kernel::detect() {
        F32Kernel::Avx512 => "avx512",
        F32Kernel::Avx2 => "avx2",
        F32Kernel::Portable => "portable",
    }
}

/// `C = α · A · B + β · C` (`m × k` times `k × n`), `C` column-major with column stride `csc`.
///
/// # Safety
/// The operands address valid memory for their shapes; `c` does not alias them.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn gemm_f32(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: Operand<f32>,
    b: Operand<f32>,
    out: Epilogue<f32>,
    c: *mut f32,
    csc: usize,
) {
    let job = Job { m, k, n, alpha, a, b, out, c, csc };
    // SAFETY (every arm): forwarded; each vector kernel is the one its CPU features detected.
    unsafe {
        match F32Kernel::detect() {
            #[cfg(target_arch = "x86_64")]
            F32Kernel::Avx512 => job.dispatch::<avx512::Avx512>(&PACK_F32),
            #[cfg(target_arch = "x86_64")]
            F32Kernel::Avx2 => job.dispatch::<avx2::Avx2>(&PACK_F32),
            _ => job.dispatch::<Portable>(&PACK_F32),
        }
    }
}

/// The f64 product (gradient checks, f64 runs and traces): the AVX-512 kernel where the CPU
/// has it, else the portable one.
///
/// # Safety
/// As [`gemm_f32`].
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn gemm_f64(
    m: usize,
    k: usize,
    n: usize,
    alpha: f64,
    a: Operand<f64>,
    b: Operand<f64>,
    out: Epilogue<f64>,
    c: *mut f64,
    csc: usize,
) {
    let job = Job { m, k, n, alpha, a, b, out, c, csc };
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: forwarded; the kernel's CPU feature was just detected.
        return unsafe { job.dispatch::<avx512::Avx512F64>(&PACK_F64) };
    }
    // SAFETY: forwarded.
    unsafe { job.dispatch::<Portable>(&PACK_F64) }
}
