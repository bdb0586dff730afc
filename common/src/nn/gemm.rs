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
//! `gemm_avx512`). CPUs with AVX2 and FMA but no AVX-512 run the f32 products on the 16 × 6
//! kernel of `gemm_avx2`, whose arithmetic per element is the AVX-512 kernel's. Other CPUs, and
//! f64 without AVX-512, use a portable 8 × 4 kernel that the compiler vectorises.

use std::cell::RefCell;

use super::Real;
use super::activation::Activation;
use super::fast_f32::AdamStep;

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
pub(crate) trait MicroKernel<T: Real> {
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

/// What a kernel does with its tile: `C ← α·AB + β·C + bias` (bias per row, optional), then
/// the [`Pointwise`] step.
#[derive(Clone, Copy)]
pub struct Epilogue<T> {
    /// `β`; with `β = 0`, `C` is not read.
    pub(crate) beta: T,
    /// The bias of the tile's first row, or null for none.
    pub(crate) bias: *const T,
    /// The element-wise step on the finished sum.
    pub(crate) pointwise: Pointwise<T>,
}

/// An element-wise step on the finished tile, while it is still in registers: a layer's
/// activation (forward) or its derivative (backward) costs no pass of its own over memory.
/// Pointers address the element at the tile's origin of a matrix laid out like `C` (same
/// column stride).
#[derive(Clone, Copy)]
pub enum Pointwise<T> {
    /// `C` as summed.
    None,
    /// `C ← f(C)`.
    Apply(Activation),
    /// `C ← f(z)` and `S ← f'(z)` for the sum `z`: a layer's forward pass when its backward
    /// pass needs the slope ([`Activation::needs_slope`]).
    WithSlope(Activation, *mut T),
    /// `C ← C · f'(z)` from a layer's kept `Y = f(Z)` and slope `S` (the same matrix as `Y`
    /// when the activation keeps none).
    Slope(Activation, *const T, *const T),
    /// Adam's step of the parameters the sum is the gradient of. The sum is not stored (the
    /// step consumes it; `C` is left with what earlier slabs wrote): a weight matrix's update
    /// costs no pass of its own over the gradient, and the gradient no memory traffic.
    Adam(AdamTile<T>),
}

/// The parameters `P` and Adam moments `M`, `V` of a gradient tile (laid out like `C`), and
/// the step's constants.
#[derive(Clone, Copy)]
pub struct AdamTile<T> {
    pub(crate) p: *mut T,
    pub(crate) m: *mut T,
    pub(crate) v: *mut T,
    pub(crate) step: *const AdamStep<T>,
}

impl<T: Real> Epilogue<T> {
    /// The epilogue of the tile whose origin is row `row`, element `offset` of `C`.
    ///
    /// # Safety
    /// The shifted pointers stay inside their matrices (the tile lies inside `C`).
    unsafe fn at(self, row: usize, offset: usize) -> Self {
        // SAFETY: the caller's contract.
        unsafe {
            Self {
                beta: self.beta,
                bias: if self.bias.is_null() { self.bias } else { self.bias.add(row) },
                pointwise: match self.pointwise {
                    Pointwise::WithSlope(f, s) => Pointwise::WithSlope(f, s.add(offset)),
                    Pointwise::Slope(f, y, s) => Pointwise::Slope(f, y.add(offset), s.add(offset)),
                    Pointwise::Adam(t) => Pointwise::Adam(AdamTile {
                        p: t.p.add(offset),
                        m: t.m.add(offset),
                        v: t.v.add(offset),
                        step: t.step,
                    }),
                    other => other,
                },
            }
        }
    }
}

/// `c ← α·v + β·c + bias[i]`, then the pointwise step, for row `i` of a tile; `at` is the
/// element's offset from the tile's origin. Raw reads and writes only: a slope may be read
/// from `c`'s own element ([`Fused::SlopeInPlace`](super::real::Fused)).
///
/// # Safety
/// `c` is the tile's origin and `c + at` is inside it; a non-null `out.bias` holds at least
/// `i + 1` values; `out.pointwise`'s matrices hold the element `at`.
#[inline(always)]
pub(crate) unsafe fn update<T: Real>(
    c: *mut T,
    at: usize,
    v: T,
    alpha: T,
    out: Epilogue<T>,
    i: usize,
) {
    // SAFETY (whole body): the caller's contract.
    unsafe {
        let c = c.add(at);
        let mut x = alpha * v;
        if out.beta != T::zero() {
            x += out.beta * c.read();
        }
        if !out.bias.is_null() {
            x += *out.bias.add(i);
        }
        let value = match out.pointwise {
            Pointwise::Adam(t) => {
                (*t.step).apply(&mut *t.p.add(at), x, &mut *t.m.add(at), &mut *t.v.add(at));
                return;
            }
            Pointwise::None => x,
            Pointwise::Apply(f) => f.value(x),
            Pointwise::WithSlope(f, s) => {
                let (y, slope) = f.value_and_slope(x);
                s.add(at).write(slope);
                y
            }
            Pointwise::Slope(f, y, s) => f.times_slope(x, y.add(at).read(), s.add(at).read()),
        };
        c.write(value);
    }
}

/// The portable kernel.
pub(crate) struct Portable;

impl<T: Real> MicroKernel<T> for Portable {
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

/// The thread's packing buffers for one scalar type; they grow to the largest block seen.
pub(crate) struct PackBuffers<T> {
    a: Vec<T>,
    b: Vec<T>,
}

impl<T: Real> PackBuffers<T> {
    const fn new() -> Self {
        Self { a: Vec::new(), b: Vec::new() }
    }
}

thread_local! {
    static PACK_F32: RefCell<PackBuffers<f32>> = const { RefCell::new(PackBuffers::new()) };
    static PACK_F64: RefCell<PackBuffers<f64>> = const { RefCell::new(PackBuffers::new()) };
}

thread_local! {
    /// Threads the products of this thread may use ([`with_gemm_threads`]); 1 by default.
    static THREADS: std::cell::Cell<usize> = const { std::cell::Cell::new(1) };
}

/// The threads this thread's products may use now (see [`with_gemm_threads`]).
pub(crate) fn gemm_threads() -> usize {
    THREADS.with(|t| t.get())
}

/// Products smaller than this many multiply–adds stay on one thread (waking another costs
/// more than it saves).
const PARALLEL_MIN_MACS: usize = 1 << 17;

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
struct Job<T> {
    m: usize,
    k: usize,
    n: usize,
    alpha: T,
    a: Operand<T>,
    b: Operand<T>,
    out: Epilogue<T>,
    c: *mut T,
    csc: usize,
}

// SAFETY: a job is only sent to a thread that runs it while the sender waits (par::join),
// on columns of `C` no other thread touches.
unsafe impl<T: Send> Send for Job<T> {}

impl<T: Real> Job<T> {
    /// Columns `from..from + n` of this product.
    ///
    /// # Safety
    /// `from + n ≤ self.n`.
    unsafe fn columns(&self, from: usize, n: usize) -> Self {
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
    unsafe fn run<K: MicroKernel<T>>(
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
    unsafe fn dispatch<K: MicroKernel<T>>(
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

/// The f32 kernel family this CPU runs: one decision for the products, the transposing pack
/// and the name runs record.
#[derive(Clone, Copy, PartialEq)]
enum F32Kernel {
    Avx512,
    Avx2,
    Portable,
}

impl F32Kernel {
    /// The widest kernel this CPU supports (feature detection is cached by `std`).
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if super::gemm_avx2::available() {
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
            F32Kernel::Avx512 => job.dispatch::<super::gemm_avx512::Avx512>(&PACK_F32),
            #[cfg(target_arch = "x86_64")]
            F32Kernel::Avx2 => job.dispatch::<super::gemm_avx2::Avx2>(&PACK_F32),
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
        return unsafe { job.dispatch::<super::gemm_avx512::Avx512F64>(&PACK_F64) };
    }
    // SAFETY: forwarded.
    unsafe { job.dispatch::<Portable>(&PACK_F64) }
}

/// The blocked product of `job` on one thread with its packing buffers `buf`.
///
/// # Safety
/// As [`gemm_f32`].
unsafe fn blocked<T: Real, K: MicroKernel<T>>(job: Job<T>, buf: &mut PackBuffers<T>) {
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

/// Packs into panels `w` wide (a kernel's `MR`, `MR_TAIL` or `NR`), `w` made a constant.
#[allow(clippy::too_many_arguments)]
unsafe fn pack_width<T: Real>(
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

/// The f32 transposing pack on AVX-512 or AVX2 (`pack_rows_transposed` of `gemm_avx512` or
/// `gemm_avx2`); false if it does not apply (another scalar type, or neither instruction set).
///
/// # Safety
/// As those packs, minus the CPU feature, which is checked here.
unsafe fn transposed_f32<T: Real>(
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
            super::gemm_avx512::pack_rows_transposed(from.cast(), sx, w, kc, panel.cast());
            true
        },
        #[cfg(target_arch = "x86_64")]
        F32Kernel::Avx2 => unsafe {
            super::gemm_avx2::pack_rows_transposed(from.cast(), sx, w, kc, panel.cast());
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
unsafe fn pack<T: Real, const W: usize>(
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

#[cfg(test)]
mod tests {
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    use crate::nn::{Activation, Mat, MatMut, Real, gemm};

    fn check<T: Real>(
        m: usize,
        k: usize,
        n: usize,
        transpose_a: bool,
        transpose_b: bool,
        beta: f64,
        rng: &mut StdRng,
    ) {
        let a: Vec<T> = (0..m * k).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
        let b: Vec<T> = (0..k * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
        let c0: Vec<T> = (0..m * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
        let am = if transpose_a { Mat::col_major(&a, k, m).t() } else { Mat::col_major(&a, m, k) };
        let bm = if transpose_b { Mat::col_major(&b, n, k).t() } else { Mat::col_major(&b, k, n) };
        let mut c = c0.clone();
        gemm(T::of(0.75), am, bm, T::of(beta), &mut MatMut::col_major(&mut c, m, n));
        let tol = if T::BYTES == 4 { 1e-5 } else { 1e-13 } * (k as f64).max(1.0);
        for j in 0..n {
            for i in 0..m {
                let dot: f64 = (0..k).map(|p| am.at(i, p).f64() * bm.at(p, j).f64()).sum();
                let expected = 0.75 * dot + beta * c0[i + j * m].f64();
                let got = c[i + j * m].f64();
                assert!(
                    (got - expected).abs() <= tol,
                    "{m}x{k}x{n} tA={transpose_a} tB={transpose_b} β={beta} at ({i},{j}): {got} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn blocked_gemm_matches_the_definition_on_edge_shapes() {
        let mut rng = StdRng::seed_from_u64(1);
        let sizes = [1, 3, 12, 13, 31, 32, 33, 65];
        for &m in &sizes {
            for &n in &sizes {
                for &k in &[1, 7, 33] {
                    let (ta, tb) = ((m + n) % 2 == 0, (m + k) % 3 == 0);
                    check::<f32>(m, k, n, ta, tb, [0.0, 1.0, 0.5][(m + n + k) % 3], &mut rng);
                    check::<f64>(m, k, n, tb, ta, [0.0, 1.0, 0.5][(m * n + k) % 3], &mut rng);
                }
            }
        }
    }

    #[test]
    fn bias_is_added_once_per_row() {
        use crate::nn::gemm_bias;
        let mut rng = StdRng::seed_from_u64(3);
        for &(m, k, n) in &[(1, 1, 1), (13, 5, 7), (33, 300, 14), (200, 0, 3), (45, 17, 29)] {
            let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
            let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let bias: Vec<f32> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut c = vec![f32::NAN; m * n];
            let (am, bm) = (Mat::col_major(&a, m, k), Mat::col_major(&b, k, n));
            gemm_bias(am, bm, &bias, &mut MatMut::col_major(&mut c, m, n));
            for j in 0..n {
                for i in 0..m {
                    let dot: f64 = (0..k).map(|p| am.at(i, p) as f64 * bm.at(p, j) as f64).sum();
                    let expected = dot + bias[i] as f64;
                    assert!(
                        (c[i + j * m] as f64 - expected).abs() < 1e-5 * (k as f64 + 1.0),
                        "{m}x{k}x{n} ({i},{j})"
                    );
                }
            }
        }
    }

    #[test]
    fn blocked_gemm_crosses_every_block_boundary() {
        // k > KC, m > MC, and n > NC exercise the slab, block and panel loops together.
        let mut rng = StdRng::seed_from_u64(2);
        check::<f32>(200, 300, 40, false, true, 1.0, &mut rng);
        check::<f32>(40, 520, 3100, true, false, 0.0, &mut rng);
        check::<f64>(197, 261, 29, true, true, 0.5, &mut rng);
    }

    /// The fused activation and derivative equal the product followed by the slice kernels,
    /// on full tiles, edge tiles and a depth of two slabs (where only the last may activate).
    fn fused_matches_unfused<T: Real>(rng: &mut StdRng, tol: f64) {
        use crate::nn::real::{Fused, product};
        let all = [
            Activation::Identity,
            Activation::Relu,
            Activation::Silu,
            Activation::Tanh,
            Activation::Sigmoid,
        ];
        for &(m, k, n) in &[(64, 40, 24), (45, 17, 29), (33, 300, 14), (7, 1, 3)] {
            let a: Vec<T> = (0..m * k).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
            let b: Vec<T> = (0..k * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
            let bias: Vec<T> = (0..m).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
            let d: Vec<T> = (0..m * n).map(|_| T::of(rng.random_range(-1.0..1.0))).collect();
            let (am, bm) = (Mat::col_major(&a, m, k), Mat::col_major(&b, k, n));
            let mut z = vec![T::zero(); m * n];
            crate::nn::gemm_bias(am, bm, &bias, &mut MatMut::col_major(&mut z, m, n));
            let close = |got: &[T], want: &[T], what: &str| {
                for (i, (g, w)) in got.iter().zip(want).enumerate() {
                    let (g, w) = (g.f64(), w.f64());
                    assert!(
                        (g - w).abs() <= tol * (1.0 + w.abs()),
                        "{what} {m}x{k}x{n} [{i}]: {g} vs {w}"
                    );
                }
            };
            for f in all {
                let mut y_want = vec![T::zero(); m * n];
                f.forward(&z, &mut y_want);
                let s_want: Vec<T> = z.iter().map(|&z| f.value_and_slope(z).1).collect();
                let (mut y_got, mut s_got) = (vec![T::zero(); m * n], vec![T::zero(); m * n]);
                let mut c = MatMut::col_major(&mut y_got, m, n);
                product(
                    T::one(),
                    am,
                    bm,
                    T::zero(),
                    Some(&bias),
                    Fused::WithSlope(f, &mut s_got),
                    &mut c,
                );
                close(&y_got, &y_want, &format!("{f:?} with slope: y"));
                close(&s_got, &s_want, &format!("{f:?} with slope: s"));
                let mut applied = vec![T::zero(); m * n];
                let mut c = MatMut::col_major(&mut applied, m, n);
                product(T::one(), am, bm, T::zero(), Some(&bias), Fused::Apply(f), &mut c);
                close(&applied, &y_want, &format!("{f:?} apply"));
                // The derivative: with `d` as the product, c = d · f'(z).
                let eye: Vec<T> = (0..m * m)
                    .map(|i| if i % (m + 1) == 0 { T::one() } else { T::zero() })
                    .collect();
                let mut want = d.clone();
                f.backward(&y_want, &s_want, &mut want);
                let mut got = vec![T::zero(); m * n];
                let (em, dm) = (Mat::col_major(&eye, m, m), Mat::col_major(&d, m, n));
                let mut c = MatMut::col_major(&mut got, m, n);
                let fused = Fused::Slope(f, &y_want, &s_want);
                product(T::one(), em, dm, T::zero(), None, fused, &mut c);
                close(&got, &want, &format!("{f:?} slope"));
            }
        }
    }

    #[test]
    fn fused_activations_match_the_separate_passes() {
        let mut rng = StdRng::seed_from_u64(4);
        fused_matches_unfused::<f32>(&mut rng, 2e-6);
        fused_matches_unfused::<f64>(&mut rng, 0.0);
    }

    /// The f32 arithmetic every vector kernel must give bit for bit, whatever its tile: per
    /// element one FMA chain over each slab's depth from zero, stored as
    /// `fma(sum, α, fma(β, C, bias))`. A machine with another kernel then computes the same
    /// products, ReLU layers and Adam steps (the SiLU, tanh and sigmoid epilogues differ in
    /// their reciprocal and are checked to a tolerance above).
    struct FmaReference;

    impl super::MicroKernel<f32> for FmaReference {
        const MR: usize = 8;
        const NR: usize = 4;
        unsafe fn run(
            kc: usize,
            alpha: f32,
            a: *const f32,
            b: *const f32,
            out: super::Epilogue<f32>,
            c: *mut f32,
            csc: usize,
            rows: usize,
            cols: usize,
        ) {
            use super::Pointwise;
            for j in 0..cols {
                for i in 0..rows {
                    // SAFETY: i < rows, j < cols and p < kc stay inside the panels and tile.
                    unsafe {
                        let mut sum = 0.0f32;
                        for p in 0..kc {
                            sum = (*a.add(p * 8 + i)).mul_add(*b.add(p * 4 + j), sum);
                        }
                        let at = i + j * csc;
                        let bias = if out.bias.is_null() { 0.0 } else { *out.bias.add(i) };
                        let with_c =
                            if out.beta == 0.0 { bias } else { out.beta.mul_add(*c.add(at), bias) };
                        let x = sum.mul_add(alpha, with_c);
                        let relu = |x: f32| if x > 0.0 { x } else { 0.0 };
                        let value = match out.pointwise {
                            Pointwise::None | Pointwise::Apply(Activation::Identity) => x,
                            Pointwise::Apply(Activation::Relu) => relu(x),
                            Pointwise::Slope(Activation::Relu, y, _) => {
                                if *y.add(at) > 0.0 {
                                    x
                                } else {
                                    0.0
                                }
                            }
                            Pointwise::Adam(t) => {
                                let (p, m, v) = (t.p.add(at), t.m.add(at), t.v.add(at));
                                (*t.step).apply(&mut *p, x, &mut *m, &mut *v);
                                continue;
                            }
                            _ => unreachable!("not a bit-exact epilogue"),
                        };
                        *c.add(at) = value;
                    }
                }
            }
        }
    }

    #[test]
    fn f32_kernels_are_one_fma_chain_per_element() {
        use super::{AdamTile, Epilogue, Job, Operand, PackBuffers, Pointwise, blocked, gemm_f32};
        use crate::nn::fast_f32::AdamStep;
        if super::F32Kernel::detect() == super::F32Kernel::Portable {
            // The portable kernel multiplies and adds: another rounding, by design.
            eprintln!("no vector f32 kernel on this CPU: nothing to check");
            return;
        }
        let mut rng = StdRng::seed_from_u64(6);
        let step = AdamStep {
            beta: (0.9, 0.999),
            one_minus_beta: (0.1, 0.001),
            step_size: 3e-4,
            inv_bias2_sqrt: 7.0,
            eps: 1e-8,
            l2: 1e-4,
            decoupled: 0.0,
        };
        let shapes = [(256, 256, 256), (33, 300, 14), (45, 17, 29), (7, 1, 3), (40, 520, 70)];
        for (case, &(m, k, n)) in shapes.iter().enumerate() {
            let mut v = |len: usize| -> Vec<f32> {
                (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
            };
            let (a, b, c0, bias, y, p0, m0) =
                (v(m * k), v(k * n), v(m * n), v(m), v(m * n), v(m * n), v(m * n));
            let v0: Vec<f32> = v(m * n).iter().map(|x| x * x).collect();
            for variant in 0..8 {
                let (ta, tb) = (variant % 2 == 1, (variant / 2) % 2 == 1);
                let beta = [0.0, 1.0, 0.5][(variant + case) % 3];
                let ao = if ta {
                    Operand { ptr: a.as_ptr(), rs: k as isize, cs: 1 }
                } else {
                    Operand { ptr: a.as_ptr(), rs: 1, cs: m as isize }
                };
                let bo = if tb {
                    Operand { ptr: b.as_ptr(), rs: n as isize, cs: 1 }
                } else {
                    Operand { ptr: b.as_ptr(), rs: 1, cs: k as isize }
                };
                let run = |vector: bool| {
                    let (mut c, mut p, mut mo, mut vo) =
                        (c0.clone(), p0.clone(), m0.clone(), v0.clone());
                    let pointwise = match variant / 4 {
                        _ if case == 0 && variant == 7 => Pointwise::Adam(AdamTile {
                            p: p.as_mut_ptr(),
                            m: mo.as_mut_ptr(),
                            v: vo.as_mut_ptr(),
                            step: &step,
                        }),
                        0 => Pointwise::Apply(Activation::Relu),
                        _ if beta == 0.0 => {
                            Pointwise::Slope(Activation::Relu, y.as_ptr(), y.as_ptr())
                        }
                        _ => Pointwise::None,
                    };
                    let bias = if variant % 3 == 0 { std::ptr::null() } else { bias.as_ptr() };
                    let out = Epilogue { beta, bias, pointwise };
                    let c_ptr = c.as_mut_ptr();
                    // SAFETY: the operands hold m·k, k·n and m·n values in the layouts given.
                    unsafe {
                        if vector {
                            gemm_f32(m, k, n, 0.75, ao, bo, out, c_ptr, m);
                        } else {
                            let job =
                                Job { m, k, n, alpha: 0.75, a: ao, b: bo, out, c: c_ptr, csc: m };
                            blocked::<f32, FmaReference>(job, &mut PackBuffers::new());
                        }
                    }
                    let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
                    (bits(&c), bits(&p), bits(&mo), bits(&vo))
                };
                assert!(run(true) == run(false), "{m}x{k}x{n}, variant {variant}: not bit-exact");
            }
        }
    }

    #[test]
    fn two_threads_give_bit_identical_products() {
        use crate::nn::with_gemm_threads;
        let mut rng = StdRng::seed_from_u64(5);
        for &(m, k, n) in &[(256, 256, 256), (200, 37, 301), (64, 300, 25)] {
            let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
            let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let bias: Vec<f32> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
            let run = |threads| {
                let (mut y, mut s) = (vec![0.0f32; m * n], vec![0.0f32; m * n]);
                with_gemm_threads(threads, || {
                    let (am, bm) = (Mat::col_major(&a, m, k), Mat::col_major(&b, k, n));
                    let silu = crate::nn::Activation::Silu;
                    let fused = crate::nn::real::Fused::WithSlope(silu, &mut s);
                    let mut c = MatMut::col_major(&mut y, m, n);
                    crate::nn::real::product(1.0, am, bm, 0.0, Some(&bias), fused, &mut c);
                });
                (y, s)
            };
            assert_eq!(run(2), run(1), "{m}x{k}x{n}");
        }
    }
}
