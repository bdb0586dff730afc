//! The f32 GEMM micro-kernel and tile epilogues for CPUs with AVX2 and FMA but no AVX-512
//! (AMD before Zen 4, most Intel client CPUs).
//!
//! Every element of `C` gets exactly the arithmetic of the AVX-512 kernel: its sum is one
//! fused multiply–add chain over the depth of a `KC` slab starting from zero, and the store is
//! `fma(sum, α, fma(β, C, bias))` (or `fma(sum, α, bias)` for `β = 0`). Register blocking does
//! not enter an element's arithmetic, so products, ReLU and identity layers and the fused Adam
//! store are bit for bit those of an AVX-512 machine: SAC, whose networks are ReLU MLPs, runs
//! the same on both (`gemm` tests check both kernels against one scalar FMA definition). The
//! one difference is the reciprocal in SiLU, tanh and sigmoid: AVX-512's `vrcp14ps` estimate
//! has no AVX2 counterpart, so here it is a correctly rounded division, which can differ from
//! the refined estimate in the last bit.
//!
//! The tile is 16 × 6 (12 ymm accumulators, two vector loads of `A` and six broadcasts of `B`
//! per step, 15 of the 16 registers), with an 8 × 6 variant for the last ≤ 8 rows of a block.

use std::arch::x86_64::*;

use super::{Epilogue, MicroKernel, Pointwise};
use crate::nn::activation::Activation;
use crate::nn::optim::AdamStep;

/// The f32 kernels for AVX2 + FMA: 16 × 6, and 8 × 6 for the last rows of a block.
pub(crate) struct Avx2;

impl MicroKernel<f32> for Avx2 {
    const MR: usize = 16;
    const NR: usize = 6;
    const MR_TAIL: usize = 8;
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
        // SAFETY: only selected after detecting AVX2 and FMA ([`available`]).
        unsafe { kernel::<2>(kc, alpha, a, b, out, c, csc, rows, cols) }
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
        unsafe { kernel::<1>(kc, alpha, a, b, out, c, csc, rows, cols) }
    }
}

/// Whether this CPU runs the kernels of this module.
pub(crate) fn available() -> bool {
    is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
}

/// Lanes `0..live` set (`live ≤ 8`), as the integer mask `vmaskmovps` takes.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn row_mask(live: usize) -> __m256i {
    _mm256_cmpgt_epi32(_mm256_set1_epi32(live as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7))
}

/// How many depth steps ahead the kernel prefetches its `A` panel.
const PREFETCH_STEPS: usize = 8;

/// Loads 8 lanes, or those under `mask` (zero elsewhere) when not `full`.
///
/// # Safety
/// The lanes loaded are readable.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn load(p: *const f32, mask: __m256i, full: bool) -> __m256 {
    // SAFETY: the caller's contract.
    unsafe { if full { _mm256_loadu_ps(p) } else { _mm256_maskload_ps(p, mask) } }
}

/// Stores 8 lanes, or those under `mask` when not `full` (`vmaskmovps` stores are slow on
/// AMD's cores, so full tiles do without).
///
/// # Safety
/// The lanes stored are writable.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn store(p: *mut f32, mask: __m256i, full: bool, x: __m256) {
    // SAFETY: the caller's contract.
    unsafe { if full { _mm256_storeu_ps(p, x) } else { _mm256_maskstore_ps(p, mask, x) } }
}

/// `H` ymm registers (8 rows each) per column of the 6-column tile.
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn kernel<const H: usize>(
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
    // SAFETY (whole body): panel reads stay within kc·8H and kc·6 values; tile accesses stay
    // within rows × cols of the caller's tile (row-masked loads and stores, columns < cols).
    unsafe {
        let mut acc = [[_mm256_setzero_ps(); H]; 6];
        let (mut ap, mut bp) = (a, b);
        for _ in 0..kc {
            let mut av = [_mm256_setzero_ps(); H];
            for (h, v) in av.iter_mut().enumerate() {
                *v = _mm256_loadu_ps(ap.add(8 * h));
            }
            // The A panel streams from L2: ask for it PREFETCH_STEPS steps ahead (a step of
            // the 16-row panel is one 64-byte line; a prefetch never faults, so running past
            // the panel's end is harmless).
            _mm_prefetch::<_MM_HINT_T0>(ap.wrapping_add(8 * H * PREFETCH_STEPS) as *const i8);
            macro_rules! column {
                ($($j:literal)*) => {$(
                    let bj = _mm256_broadcast_ss(&*bp.add($j));
                    for h in 0..H {
                        acc[$j][h] = _mm256_fmadd_ps(av[h], bj, acc[$j][h]);
                    }
                )*};
            }
            column!(0 1 2 3 4 5);
            ap = ap.add(8 * H);
            bp = bp.add(6);
        }
        let (va, vb) = (_mm256_set1_ps(alpha), _mm256_set1_ps(out.beta));
        let mut mask = [_mm256_setzero_si256(); H];
        let (mut live, mut full) = ([0usize; H], [false; H]);
        let mut bias = [_mm256_setzero_ps(); H];
        for h in 0..H {
            live[h] = rows.saturating_sub(8 * h).min(8);
            (mask[h], full[h]) = (row_mask(live[h]), live[h] == 8);
            if live[h] > 0 && !out.bias.is_null() {
                bias[h] = load(out.bias.add(8 * h), mask[h], full[h]);
            }
        }
        for (j, acc) in acc.iter().enumerate().take(cols) {
            for (h, &v) in acc.iter().enumerate() {
                if live[h] == 0 {
                    continue;
                }
                let (m, f, at) = (mask[h], full[h], j * csc + 8 * h);
                let with_c = if out.beta == 0.0 {
                    bias[h]
                } else {
                    _mm256_fmadd_ps(vb, load(c.add(at), m, f), bias[h])
                };
                let x = _mm256_fmadd_ps(v, va, with_c);
                let x = match out.pointwise {
                    Pointwise::None => x,
                    Pointwise::Apply(act) => activate(act, x),
                    Pointwise::WithSlope(act, s) => {
                        let (y, slope) = activate_with_slope(act, x);
                        store(s.add(at), m, f, slope);
                        y
                    }
                    Pointwise::Slope(act, y, s) => {
                        let y = load(y.add(at), m, f);
                        let s = if act.needs_slope() { load(s.add(at), m, f) } else { y };
                        times_slope(act, x, y, s)
                    }
                    Pointwise::Adam(t) => {
                        let (p, mo, v) = (t.p.add(at), t.m.add(at), t.v.add(at));
                        let (pv, mv, vv) =
                            adam_lanes(&*t.step, x, load(p, m, f), load(mo, m, f), load(v, m, f));
                        store(p, m, f, pv);
                        store(mo, m, f, mv);
                        store(v, m, f, vv);
                        continue;
                    }
                };
                store(c.add(at), m, f, x);
            }
        }
    }
}

/// [`AdamStep::apply`] on 8 lanes: the operations of the scalar step in its order, so the
/// result is the scalar one (and AVX-512's) bit for bit.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn adam_lanes(
    s: &AdamStep<f32>,
    g: __m256,
    p: __m256,
    m: __m256,
    v: __m256,
) -> (__m256, __m256, __m256) {
    let k = _mm256_set1_ps;
    // Zero where |x| < 1e-30, as the scalar step's flush (NaN kept: the comparison is
    // unordered).
    let flush = |x: __m256| {
        let abs = _mm256_and_ps(x, _mm256_castsi256_ps(_mm256_set1_epi32(0x7FFF_FFFF)));
        _mm256_and_ps(_mm256_cmp_ps::<_CMP_NLT_UQ>(abs, k(1e-30)), x)
    };
    let ((b1, b2), (c1, c2)) = (s.beta, s.one_minus_beta);
    let gi = _mm256_add_ps(g, _mm256_mul_ps(k(s.l2), p));
    let m = flush(_mm256_add_ps(_mm256_mul_ps(k(b1), m), _mm256_mul_ps(k(c1), gi)));
    let g2 = _mm256_mul_ps(_mm256_mul_ps(k(c2), gi), gi);
    let v = flush(_mm256_add_ps(_mm256_mul_ps(k(b2), v), g2));
    let denom = _mm256_add_ps(_mm256_mul_ps(_mm256_sqrt_ps(v), k(s.inv_bias2_sqrt)), k(s.eps));
    let shrunk = _mm256_mul_ps(p, k(1.0 - s.decoupled));
    let p = _mm256_sub_ps(shrunk, _mm256_div_ps(_mm256_mul_ps(k(s.step_size), m), denom));
    (p, m, v)
}

/// `eˣ` of 8 lanes, the operations of AVX-512's (`2ᵏ` from exponent bits instead of
/// `vscalefps`: the clamp keeps `k` in [−126, 127], where both are one correctly rounded
/// product).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn exp(x: __m256) -> __m256 {
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-87.3)), _mm256_set1_ps(88.3));
    let scaled = _mm256_mul_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E));
    let k = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(scaled);
    let r = _mm256_fnmadd_ps(k, _mm256_set1_ps(0.693_359_4), x);
    let r = _mm256_fnmadd_ps(k, _mm256_set1_ps(-2.121_944_4e-4), r);
    let mut p = _mm256_set1_ps(1.987_569_1e-4);
    for c in [1.398_199_9e-3, 8.333_452e-3, 4.166_579_6e-2, 1.666_666_5e-1, 0.5] {
        p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c));
    }
    let e_r = _mm256_fmadd_ps(p, _mm256_mul_ps(r, r), _mm256_add_ps(r, _mm256_set1_ps(1.0)));
    let two_k =
        _mm256_slli_epi32::<23>(_mm256_add_epi32(_mm256_cvtps_epi32(k), _mm256_set1_epi32(127)));
    _mm256_mul_ps(e_r, _mm256_castsi256_ps(two_k))
}

/// `1/x`, correctly rounded.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn reciprocal(x: __m256) -> __m256 {
    _mm256_div_ps(_mm256_set1_ps(1.0), x)
}

/// `f(z)` of 8 lanes, as [`Activation::value`].
#[inline]
#[target_feature(enable = "avx2,fma")]
fn activate(f: Activation, z: __m256) -> __m256 {
    let one = _mm256_set1_ps(1.0);
    match f {
        Activation::Identity => z,
        Activation::Relu => _mm256_max_ps(z, _mm256_setzero_ps()),
        Activation::Silu => _mm256_mul_ps(
            z,
            reciprocal(_mm256_add_ps(one, exp(_mm256_sub_ps(_mm256_setzero_ps(), z)))),
        ),
        Activation::Tanh => {
            let e = exp(_mm256_add_ps(z, z));
            _mm256_fnmadd_ps(_mm256_set1_ps(2.0), reciprocal(_mm256_add_ps(e, one)), one)
        }
        Activation::Sigmoid => {
            reciprocal(_mm256_add_ps(one, exp(_mm256_sub_ps(_mm256_setzero_ps(), z))))
        }
    }
}

/// `(f(z), f'(z))` of 8 lanes, as [`Activation::value_and_slope`].
#[inline]
#[target_feature(enable = "avx2,fma")]
fn activate_with_slope(f: Activation, z: __m256) -> (__m256, __m256) {
    let one = _mm256_set1_ps(1.0);
    match f {
        Activation::Silu => {
            let s = reciprocal(_mm256_add_ps(one, exp(_mm256_sub_ps(_mm256_setzero_ps(), z))));
            let y = _mm256_mul_ps(z, s);
            (y, _mm256_fmadd_ps(y, _mm256_sub_ps(one, s), s))
        }
        f => {
            let y = activate(f, z);
            (y, times_slope(f, one, y, one))
        }
    }
}

/// `d · f'(z)` of 8 lanes given `y = f(z)` and the kept slope `s`, as
/// [`Activation::times_slope`].
#[inline]
#[target_feature(enable = "avx2,fma")]
fn times_slope(f: Activation, d: __m256, y: __m256, s: __m256) -> __m256 {
    let one = _mm256_set1_ps(1.0);
    match f {
        Activation::Identity => d,
        Activation::Relu => _mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(y, _mm256_setzero_ps()), d),
        Activation::Silu => _mm256_mul_ps(d, s),
        Activation::Tanh => _mm256_mul_ps(d, _mm256_fnmadd_ps(y, y, one)),
        Activation::Sigmoid => _mm256_mul_ps(d, _mm256_mul_ps(y, _mm256_sub_ps(one, y))),
    }
}

/// `y = z σ(z)` with the GEMM epilogue's arithmetic ([`activate`]), so a separate SiLU pass
/// gives the bits of a fused one, as on AVX-512.
///
/// # Safety
/// The CPU has AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn silu_forward(z: &[f32], y: &mut [f32]) {
    let n = z.len().min(y.len());
    for start in (0..n).step_by(8) {
        let live = (n - start).min(8);
        let (mask, full) = (row_mask(live), live == 8);
        // SAFETY: the mask limits every access to indices below n.
        unsafe {
            let zv = load(z.as_ptr().add(start), mask, full);
            store(y.as_mut_ptr().add(start), mask, full, activate(Activation::Silu, zv));
        }
    }
}

/// Packs `w` rows that are contiguous along the depth (row `x` at `from + x·sx`) into
/// step-major panel order (`panel[p·w + x]`): 8 × 8 blocks are transposed in registers, the
/// depth tail below 8 is copied one value at a time.
///
/// # Safety
/// Rows `0..w` and depths `0..kc` of `from` are readable, `panel` holds `w · kc` values, and
/// the CPU has AVX2.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn pack_rows_transposed(
    from: *const f32,
    sx: isize,
    w: usize,
    kc: usize,
    panel: *mut f32,
) {
    let blocks = kc / 8;
    // SAFETY (whole body): every read is row x < w, depth p < kc; every write is below w · kc
    // (masked to the panel's width).
    unsafe {
        for x0 in (0..w).step_by(8) {
            let rows = (w - x0).min(8);
            let mask = row_mask(rows);
            let base = from.offset(x0 as isize * sx);
            for blk in 0..blocks {
                let p0 = blk * 8;
                let r: [__m256; 8] = std::array::from_fn(|j| {
                    if j < rows {
                        _mm256_loadu_ps(base.offset(j as isize * sx).add(p0))
                    } else {
                        _mm256_setzero_ps()
                    }
                });
                for (q, col) in transpose8(r).iter().enumerate() {
                    // A panel narrower than 8 (B's, 6 wide) takes whole stores: the 8 − w
                    // zero lanes land on the next step's first values, which the next store
                    // writes. Only a store with nothing after it inside the panel is masked.
                    let last = blk + 1 == blocks && q == 7 && blocks * 8 == kc;
                    let whole = rows == 8 || (w < 8 && !last);
                    store(panel.add((p0 + q) * w + x0), mask, whole, *col);
                }
            }
            for p in blocks * 8..kc {
                for x in 0..rows {
                    *panel.add(p * w + x0 + x) = *base.offset(x as isize * sx).add(p);
                }
            }
        }
    }
}

/// Transposes 8 rows of 8 into 8 columns: `out[q][j] = r[j][q]`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn transpose8(r: [__m256; 8]) -> [__m256; 8] {
    // t: pairs of rows interleaved within 128-bit lanes.
    let t: [__m256; 8] = std::array::from_fn(|i| {
        let (a, b) = (r[i & !1], r[i | 1]);
        if i % 2 == 0 { _mm256_unpacklo_ps(a, b) } else { _mm256_unpackhi_ps(a, b) }
    });
    // u[4g + c]: rows 4g..4g+3 of columns c and c + 4 (one per 128-bit lane).
    let u: [__m256; 8] = std::array::from_fn(|i| {
        let (g, c) = (i / 4, i % 4);
        let (a, b) = (t[4 * g + c / 2], t[4 * g + 2 + c / 2]);
        if c % 2 == 0 { _mm256_shuffle_ps::<0x44>(a, b) } else { _mm256_shuffle_ps::<0xEE>(a, b) }
    });
    std::array::from_fn(|q| {
        let c = q % 4;
        if q < 4 {
            _mm256_permute2f128_ps::<0x20>(u[c], u[4 + c])
        } else {
            _mm256_permute2f128_ps::<0x31>(u[c], u[4 + c])
        }
    })
}
