//! The GEMM micro-kernels for CPUs with AVX-512F: f32 32 × 12 (24 zmm accumulators, two vector
//! loads of `A` and twelve broadcasts of `B` per step) with a 16 × 12 variant for the last ≤ 16
//! rows of a block, f64 16 × 12 with an 8 × 12 tail, the fused epilogues of a finished f32 tile
//! (activations and the Adam store, from `fast_f32::avx512`) and the 16 × 16 transposing pack.
//! Each element's sum is one FMA chain over a `KC` slab, as in `avx2`.

use std::arch::x86_64::*;

use super::{Epilogue, MicroKernel, Pointwise, update};
use crate::nn::fast_f32::avx512::{activate, activate_with_slope, adam_lanes, times_slope};
use crate::nn::optim::AdamStep;

/// Packs `w` rows that are contiguous along the depth (row `x` at `from + x·sx`) into
/// step-major panel order (`panel[p·w + x]`): 16 × 16 blocks are transposed in registers
/// (4 shuffle stages), the depth tail below 16 is copied one value at a time.
///
/// # Safety
/// Rows `0..w` and depths `0..kc` of `from` are readable, `panel` holds `w · kc` values,
/// and the CPU has AVX-512F.
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn pack_rows_transposed(
    from: *const f32,
    sx: isize,
    w: usize,
    kc: usize,
    panel: *mut f32,
) {
    let blocks = kc / 16;
    // SAFETY (whole body): every read is row x < w, depth p < kc; every write is below
    // w · kc (masked to the panel's width).
    unsafe {
        for x0 in (0..w).step_by(16) {
            let rows = (w - x0).min(16);
            let mask: __mmask16 = if rows == 16 { 0xFFFF } else { (1u16 << rows) - 1 };
            let base = from.offset(x0 as isize * sx);
            for blk in 0..blocks {
                let p0 = blk * 16;
                let r: [__m512; 16] = std::array::from_fn(|j| {
                    if j < rows {
                        _mm512_loadu_ps(base.offset(j as isize * sx).add(p0))
                    } else {
                        _mm512_setzero_ps()
                    }
                });
                let cols = transpose16(r);
                for (q, col) in cols.iter().enumerate() {
                    _mm512_mask_storeu_ps(panel.add((p0 + q) * w + x0), mask, *col);
                }
            }
            for p in blocks * 16..kc {
                for x in 0..rows {
                    *panel.add(p * w + x0 + x) = *base.offset(x as isize * sx).add(p);
                }
            }
        }
    }
}

/// Transposes 16 rows of 16 into 16 columns: `out[q][j] = r[j][q]`.
#[inline]
#[target_feature(enable = "avx512f")]
fn transpose16(r: [__m512; 16]) -> [__m512; 16] {
    let pd = _mm512_castps_pd;
    let ps = _mm512_castpd_ps;
    // t: pairs of rows interleaved within 128-bit lanes.
    let t: [__m512; 16] = std::array::from_fn(|i| {
        let (a, b) = (r[i & !1], r[i | 1]);
        if i % 2 == 0 { _mm512_unpacklo_ps(a, b) } else { _mm512_unpackhi_ps(a, b) }
    });
    // u[4g + c]: rows 4g..4g+3 of columns c, c+4, c+8, c+12 (one per 128-bit lane).
    let u: [__m512; 16] = std::array::from_fn(|i| {
        let (g, c) = (i / 4, i % 4);
        let (a, b) = (pd(t[4 * g + (c / 2)]), pd(t[4 * g + 2 + (c / 2)]));
        if c % 2 == 0 { ps(_mm512_unpacklo_pd(a, b)) } else { ps(_mm512_unpackhi_pd(a, b)) }
    });
    // v[2c + h] (h: columns c or c + 4 of the lane pairs), rows 0..7 and 8..15.
    let half = |lo: usize| -> [__m512; 8] {
        std::array::from_fn(|i| {
            let (c, h) = (i / 2, i % 2);
            let (a, b) = (u[lo + c], u[lo + 4 + c]);
            if h == 0 {
                _mm512_shuffle_f32x4::<0x88>(a, b)
            } else {
                _mm512_shuffle_f32x4::<0xDD>(a, b)
            }
        })
    };
    let (v, w) = (half(0), half(8));
    // v[2c]: columns c, c + 8; v[2c + 1]: columns c + 4, c + 12 (rows 0..7).
    let mut out = [_mm512_setzero_ps(); 16];
    for c in 0..4 {
        for h in 0..2 {
            let (a, b) = (v[2 * c + h], w[2 * c + h]);
            let col = c + 4 * h;
            out[col] = _mm512_shuffle_f32x4::<0x88>(a, b);
            out[col + 8] = _mm512_shuffle_f32x4::<0xDD>(a, b);
        }
    }
    out
}

/// The f32 kernels for AVX-512F: 32 × 12 (24 accumulators), and 16 × 12 for the last
/// rows of a block when at most 16 are left.
pub(crate) struct Avx512;

impl MicroKernel<f32> for Avx512 {
    const MR: usize = 32;
    const NR: usize = 12;
    const MR_TAIL: usize = 16;
    unsafe fn run(
        kc: usize,
        alpha: f32,
        a: *const f32,
        b: *const f32,
        out: Epilogue<f32>,
        c: *mut f32,
        csc: usize,
        rows: usize,
        cols: usize,
    ) {
        // SAFETY: only selected after `is_x86_feature_detected!("avx512f")`.
        unsafe { with_store_lines::<2>(kc, alpha, a, b, out, c, csc, rows, cols) }
    }
    unsafe fn run_tail(
        kc: usize,
        alpha: f32,
        a: *const f32,
        b: *const f32,
        out: Epilogue<f32>,
        c: *mut f32,
        csc: usize,
        rows: usize,
        cols: usize,
    ) {
        // SAFETY: as `run`.
        unsafe { with_store_lines::<1>(kc, alpha, a, b, out, c, csc, rows, cols) }
    }
}

/// How many depth steps ahead the kernel prefetches its `A` panel.
const PREFETCH_STEPS: usize = 8;

/// The matrices the fused training step's stores write and read (forward with slope,
/// in-place derivative, Adam), and how many: the kernel fetches them for writing, a
/// column's lines per depth step, so the stores find their lines in L1 instead of stalling
/// after the FMA loop on reads for ownership (the step's working set is larger than L2).
/// Other products are left to the hardware: prefetching their tiles made in-cache products
/// and the MLP step 2–4 % slower, and so did the mere check in the loop, hence a kernel
/// without it.
fn store_lines(out: &Epilogue<f32>, c: *mut f32) -> ([*const f32; 3], usize) {
    let c = c as *const f32;
    match out.pointwise {
        Pointwise::Adam(t) => ([t.p as *const f32, t.m, t.v], 3),
        Pointwise::WithSlope(_, s) => ([c, s, c], 2),
        // In place: the fused step's (an out-of-place derivative is a plain backward pass,
        // often in cache).
        Pointwise::Slope(_, y, s) if s == c => ([c, y, c], 2),
        Pointwise::Slope(..) | Pointwise::None | Pointwise::Apply(_) => ([c; 3], 0),
    }
}

/// [`kernel`] with `H` zmm registers per column, prefetching for the store if
/// [`store_lines`] names lines.
#[target_feature(enable = "avx512f")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn with_store_lines<const H: usize>(
    kc: usize,
    alpha: f32,
    a: *const f32,
    b: *const f32,
    out: Epilogue<f32>,
    c: *mut f32,
    csc: usize,
    rows: usize,
    cols: usize,
) {
    // SAFETY: the caller's contract (`MicroKernel::run`).
    unsafe {
        match store_lines(&out, c) {
            (_, 0) => kernel::<H, false>(kc, alpha, a, b, out, c, csc, rows, cols, [c; 3], 0),
            (l, n) => kernel::<H, true>(kc, alpha, a, b, out, c, csc, rows, cols, l, n),
        }
    }
}

/// `H` zmm registers (16 rows each) per column of the 12-column tile; with `PREFETCH`,
/// the first `targets` of `lines` are fetched for the store ([`store_lines`]).
#[target_feature(enable = "avx512f")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn kernel<const H: usize, const PREFETCH: bool>(
    kc: usize,
    alpha: f32,
    a: *const f32,
    b: *const f32,
    out: Epilogue<f32>,
    c: *mut f32,
    csc: usize,
    rows: usize,
    cols: usize,
    lines: [*const f32; 3],
    targets: usize,
) {
    // SAFETY (whole body): panel reads stay within kc·16H and kc·12 values; tile writes
    // stay within rows × cols of the caller's tile (row-masked stores, columns below cols).
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); H]; 12];
        let (mut ap, mut bp) = (a, b);
        for step in 0..kc {
            if PREFETCH && step < cols {
                for &base in &lines[..targets] {
                    for off in [0, 8 * H, 16 * H - 1] {
                        _mm_prefetch::<_MM_HINT_ET0>(
                            base.wrapping_add(step * csc + off) as *const i8
                        );
                    }
                }
            }
            let mut av = [_mm512_setzero_ps(); H];
            for (h, v) in av.iter_mut().enumerate() {
                *v = _mm512_loadu_ps(ap.add(16 * h));
                // The A panel streams from L2: ask for it PREFETCH_STEPS steps ahead
                // (a prefetch never faults, so running past the panel's end is harmless).
                _mm_prefetch::<_MM_HINT_T0>(
                    ap.wrapping_add(16 * (H * PREFETCH_STEPS + h)) as *const i8
                );
            }
            macro_rules! column {
                ($($j:literal)*) => {$(
                    let bj = _mm512_set1_ps(*bp.add($j));
                    for h in 0..H {
                        acc[$j][h] = _mm512_fmadd_ps(av[h], bj, acc[$j][h]);
                    }
                )*};
            }
            column!(0 1 2 3 4 5 6 7 8 9 10 11);
            ap = ap.add(16 * H);
            bp = bp.add(12);
        }
        // The store: masked by rows (so an edge tile takes the same vector path), one
        // column at a time up to `cols`.
        let (va, vb) = (_mm512_set1_ps(alpha), _mm512_set1_ps(out.beta));
        let mut mask = [0 as __mmask16; H];
        let mut bias = [_mm512_setzero_ps(); H];
        for h in 0..H {
            let live = rows.saturating_sub(16 * h).min(16);
            mask[h] = ((1u32 << live) - 1) as __mmask16;
            if !out.bias.is_null() {
                bias[h] = _mm512_maskz_loadu_ps(mask[h], out.bias.add(16 * h));
            }
        }
        for (j, acc) in acc.iter().enumerate().take(cols) {
            for (h, &v) in acc.iter().enumerate() {
                let (m, at) = (mask[h], j * csc + 16 * h);
                if m == 0 {
                    continue;
                }
                let with_c = if out.beta == 0.0 {
                    bias[h]
                } else {
                    _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m, c.add(at)), bias[h])
                };
                let x = _mm512_fmadd_ps(v, va, with_c);
                let x = match out.pointwise {
                    Pointwise::None => x,
                    Pointwise::Apply(f) => activate(f, x),
                    Pointwise::WithSlope(f, s) => {
                        let (y, slope) = activate_with_slope(f, x);
                        _mm512_mask_storeu_ps(s.add(at), m, slope);
                        y
                    }
                    Pointwise::Slope(f, y, s) => {
                        let y = _mm512_maskz_loadu_ps(m, y.add(at));
                        let s =
                            if f.needs_slope() { _mm512_maskz_loadu_ps(m, s.add(at)) } else { y };
                        times_slope(f, x, y, s)
                    }
                    Pointwise::Adam(t) => {
                        let (p, mo, v) = (t.p.add(at), t.m.add(at), t.v.add(at));
                        adam_store(&*t.step, x, m, p, mo, v);
                        continue;
                    }
                };
                _mm512_mask_storeu_ps(c.add(at), m, x);
            }
        }
    }
}

/// Adam's step of the 16 parameters under `mask` along the gradient `g`
/// ([`adam_lanes`], loaded and stored).
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn adam_store(
    s: &AdamStep<f32>,
    g: __m512,
    mask: __mmask16,
    p: *mut f32,
    m: *mut f32,
    v: *mut f32,
) {
    // SAFETY: the caller's tile holds the masked elements of p, m and v.
    unsafe {
        let (pv, mv, vv) = adam_lanes(
            s,
            g,
            _mm512_maskz_loadu_ps(mask, p),
            _mm512_maskz_loadu_ps(mask, m),
            _mm512_maskz_loadu_ps(mask, v),
        );
        _mm512_mask_storeu_ps(p, mask, pv);
        _mm512_mask_storeu_ps(m, mask, mv);
        _mm512_mask_storeu_ps(v, mask, vv);
    }
}

/// The f64 kernels for AVX-512F: 16 × 12 (24 zmm accumulators of 8 lanes), and 8 × 12
/// for the last ≤ 8 rows of a block. The store goes through the portable [`update`]
/// (`MR · NR` scalar steps against `kc · MR · NR` multiply–adds), so every epilogue, Adam
/// included, is the one the portable kernel applies.
pub(crate) struct Avx512F64;

impl MicroKernel<f64> for Avx512F64 {
    const MR: usize = 16;
    const NR: usize = 12;
    const MR_TAIL: usize = 8;
    unsafe fn run(
        kc: usize,
        alpha: f64,
        a: *const f64,
        b: *const f64,
        out: Epilogue<f64>,
        c: *mut f64,
        csc: usize,
        rows: usize,
        cols: usize,
    ) {
        // SAFETY: only selected after `is_x86_feature_detected!("avx512f")`.
        unsafe { kernel_f64::<2>(kc, alpha, a, b, out, c, csc, rows, cols) }
    }
    unsafe fn run_tail(
        kc: usize,
        alpha: f64,
        a: *const f64,
        b: *const f64,
        out: Epilogue<f64>,
        c: *mut f64,
        csc: usize,
        rows: usize,
        cols: usize,
    ) {
        // SAFETY: as `run`.
        unsafe { kernel_f64::<1>(kc, alpha, a, b, out, c, csc, rows, cols) }
    }
}

/// `H` zmm registers (8 rows each) per column of the 12-column f64 tile.
#[target_feature(enable = "avx512f")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn kernel_f64<const H: usize>(
    kc: usize,
    alpha: f64,
    a: *const f64,
    b: *const f64,
    out: Epilogue<f64>,
    c: *mut f64,
    csc: usize,
    rows: usize,
    cols: usize,
) {
    // SAFETY (whole body): panel reads stay within kc·8H and kc·12 values; the store
    // writes rows × cols of the caller's tile.
    unsafe {
        let mut acc = [[_mm512_setzero_pd(); H]; 12];
        let (mut ap, mut bp) = (a, b);
        for _ in 0..kc {
            let mut av = [_mm512_setzero_pd(); H];
            for (h, v) in av.iter_mut().enumerate() {
                *v = _mm512_loadu_pd(ap.add(8 * h));
            }
            macro_rules! column {
                ($($j:literal)*) => {$(
                    let bj = _mm512_set1_pd(*bp.add($j));
                    for h in 0..H {
                        acc[$j][h] = _mm512_fmadd_pd(av[h], bj, acc[$j][h]);
                    }
                )*};
            }
            column!(0 1 2 3 4 5 6 7 8 9 10 11);
            ap = ap.add(8 * H);
            bp = bp.add(12);
        }
        let mut tile = [0.0f64; 16];
        for (j, acc) in acc.iter().enumerate().take(cols) {
            for (h, &v) in acc.iter().enumerate() {
                _mm512_storeu_pd(tile.as_mut_ptr().add(8 * h), v);
            }
            for (i, &v) in tile.iter().enumerate().take(rows) {
                update(c, i + j * csc, v, alpha, out, i);
            }
        }
    }
}
