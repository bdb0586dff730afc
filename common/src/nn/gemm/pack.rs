//! Packing: the thread's buffers, and `A` and `B` copied into zero-padded `MR`-tall and
//! `NR`-wide panels, step-major (transposed with vector loads where the CPU has them).

use super::*;

/// The thread's packing buffers for one scalar type; they grow to the largest block seen.
pub(crate) struct PackBuffers<T> {
    pub(super) a: Vec<T>,
    pub(super) b: Vec<T>,
}

impl<T: Scalar> PackBuffers<T> {
    pub(super) const fn new() -> Self {
        Self { a: Vec::new(), b: Vec::new() }
    }
}

thread_local! {
    pub(super) static PACK_F32: RefCell<PackBuffers<f32>> = const { RefCell::new(PackBuffers::new()) };
    pub(super) static PACK_F64: RefCell<PackBuffers<f64>> = const { RefCell::new(PackBuffers::new()) };
}

/// Packs into panels `w` wide (a kernel's `MR`, `MR_TAIL` or `NR`), `w` made a constant.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn pack_width<T: Scalar>(
    w: usize,
    dst: &mut [T],
    src: Operand<T>,
    r0: usize,
    d0: usize,
    kc: usize,
    len: usize,
    rows_of_a: bool,
) {
    // SAFETY: forwarded.
    unsafe {
        match w {
            4 => pack::<T, 4>(dst, src, r0, d0, kc, len, rows_of_a),
            6 => pack::<T, 6>(dst, src, r0, d0, kc, len, rows_of_a),
            8 => pack::<T, 8>(dst, src, r0, d0, kc, len, rows_of_a),
            12 => pack::<T, 12>(dst, src, r0, d0, kc, len, rows_of_a),
            16 => pack::<T, 16>(dst, src, r0, d0, kc, len, rows_of_a),
            32 => pack::<T, 32>(dst, src, r0, d0, kc, len, rows_of_a),
            _ => unreachable!("no kernel has panels {w} wide"),
        }
    }
}

/// The f32 transposing pack on AVX-512 or AVX2 (`pack_rows_transposed` of `avx512` or
/// `avx2`); false if it does not apply (another scalar type, or neither instruction set).
///
/// # Safety
/// As those packs, minus the CPU feature, which is checked here.
pub(super) unsafe fn transposed_f32<T: Scalar>(
    panel: *mut T,
    from: *const T,
    sx: isize,
    w: usize,
    kc: usize,
) -> bool {
    if std::any::TypeId::of::<T>() != std::any::TypeId::of::<f32>() {
        return false;
    }
    // SAFETY (every arm): T is f32 (checked), so the casts are identities; each pack is the
    // one its CPU features detected; the rest is forwarded.
    match F32Kernel::detect() {
        #[cfg(target_arch = "x86_64")]
        F32Kernel::Avx512 => unsafe {
            avx512::pack_rows_transposed(from.cast(), sx, w, kc, panel.cast());
            true
        },
        #[cfg(target_arch = "x86_64")]
        F32Kernel::Avx2 => unsafe {
            avx2::pack_rows_transposed(from.cast(), sx, w, kc, panel.cast());
            true
        },
        _ => {
            let _ = (panel, from, sx, w, kc);
            false
        }
    }
}

/// Packs a block into step-major panels of width `W`, zero-padded.
///
/// For `A` (`rows_of_a = true`): the block is rows `r0..r0+len`, depth `d0..d0+kc`; panel `q`
/// holds, for each depth step `p`, the `W` rows `q·W..`. For `B`: the block is depth
/// `r0..r0+kc` (here `r0` is the depth start) and columns `d0..d0+len`.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn pack<T: Scalar, const W: usize>(
    dst: &mut [T],
    src: Operand<T>,
    r0: usize,
    d0: usize,
    kc: usize,
    len: usize,
    rows_of_a: bool,
) {
    // In panel coordinates: x runs across the panel's width, p along the depth.
    let base = r0 as isize * src.rs + d0 as isize * src.cs;
    let (sx, sp) = if rows_of_a { (src.rs, src.cs) } else { (src.cs, src.rs) };
    let panels = len.div_ceil(W);
    assert!(dst.len() >= panels * W * kc, "packing buffer too small");
    let out = dst.as_mut_ptr();
    // SAFETY (whole body): x < width ≤ W and p < kc address the operand's block, which the
    // caller vouched for; writes stay below panels · W · kc, checked above.
    unsafe {
        for q in 0..panels {
            let panel = out.add(q * W * kc);
            let width = W.min(len - q * W);
            let from = src.ptr.offset(base + (q * W) as isize * sx);
            if width == W && sx == 1 {
                for p in 0..kc {
                    std::ptr::copy_nonoverlapping(
                        from.offset(p as isize * sp),
                        panel.add(p * W),
                        W,
                    );
                }
            } else if width == W && sp == 1 && transposed_f32(panel, from, sx, W, kc) {
                // Packed by the register transpose.
            } else if width == W {
                for p in 0..kc {
                    let row = from.offset(p as isize * sp);
                    let to = panel.add(p * W);
                    for x in 0..W {
                        *to.add(x) = *row.offset(x as isize * sx);
                    }
                }
            } else {
                for p in 0..kc {
                    let row = from.offset(p as isize * sp);
                    let to = panel.add(p * W);
                    for x in 0..W {
                        *to.add(x) =
                            if x < width { *row.offset(x as isize * sx) } else { T::zero() };
                    }
                }
            }
        }
    }
}
