//! [`Scalar`]: the scalar types networks run in (f32 for training, f64 for gradient checks), and
//! strided matrix views with one GEMM entry point.
//!
//! Matrices are column-major views over slices with explicit row and column strides, so a
//! transpose is a view (swap the strides), never a copy. The product is rewsac's own blocked
//! GEMM ([`mod@super::gemm`]), whose packing buffers live for the thread: matrixmultiply (what
//! nalgebra calls for large products) allocates them on every call, nalgebra's own `gemm`
//! falls back to a naive loop whenever a dimension is ≤ 5 (a Q head's single output), and its
//! `tr_mul` runs at 6 % of peak on this CPU (toolchain notes §3).

use std::fmt::Debug;

use super::activation::Activation;
use super::gemm::{AdamTile, Epilogue, Operand, Pointwise};
use super::optim::AdamStep;
use super::optim::FusedAdam;

/// A floating-point scalar of the networks.
pub trait Scalar: nalgebra::RealField + Copy + Default + Debug + Send + Sync + 'static {
    /// `x` rounded to this type.
    fn of(x: f64) -> Self;
    /// This value as f64.
    fn f64(self) -> f64;
    /// `eˣ`: exact for f64; for f32 the vectorisable [`super::fast_f32::exp`].
    fn fast_exp(self) -> Self;
    /// `tanh x`: exact for f64; for f32 [`super::fast_f32::tanh`].
    fn fast_tanh(self) -> Self;
    /// `ln(1 + x)`: exact for f64; for f32 [`super::fast_f32::ln_1p`].
    fn fast_ln_1p(self) -> Self;
    /// Size in bytes, and the tag snapshots record (4 or 8).
    const BYTES: usize;
    /// Appends the little-endian bytes.
    fn put_le(self, out: &mut Vec<u8>);
    /// Reads from the first `BYTES` little-endian bytes.
    fn get_le(bytes: &[u8]) -> Self;
    /// `c = alpha · a · b + beta · c (+ bias per row)`, then `out`'s pointwise step, on raw
    /// strided storage.
    ///
    /// # Safety
    /// Every element addressed by the shapes and strides must lie inside the allocations, `c`
    /// must not alias `a` or `b`, a non-null `out.bias` holds `m` values, and the pointwise
    /// matrices hold `m × n` values with `c`'s column stride.
    #[allow(clippy::too_many_arguments)]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        alpha: Self,
        a: *const Self,
        rsa: isize,
        csa: isize,
        b: *const Self,
        rsb: isize,
        csb: isize,
        out: Epilogue<Self>,
        c: *mut Self,
        rsc: isize,
        csc: isize,
    );
}

macro_rules! impl_real {
    ($t:ty, $gemm:path, $exp:expr, $tanh:expr, $ln_1p:expr) => {
        impl Scalar for $t {
            #[inline(always)]
            fn of(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn fast_exp(self) -> Self {
                $exp(self)
            }
            #[inline(always)]
            fn fast_tanh(self) -> Self {
                $tanh(self)
            }
            #[inline(always)]
            fn fast_ln_1p(self) -> Self {
                $ln_1p(self)
            }
            const BYTES: usize = std::mem::size_of::<$t>();
            fn put_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get_le(bytes: &[u8]) -> Self {
                let mut b = [0u8; std::mem::size_of::<$t>()];
                b.copy_from_slice(&bytes[..std::mem::size_of::<$t>()]);
                <$t>::from_le_bytes(b)
            }
            unsafe fn gemm_raw(
                m: usize,
                k: usize,
                n: usize,
                alpha: Self,
                a: *const Self,
                rsa: isize,
                csa: isize,
                b: *const Self,
                rsb: isize,
                csb: isize,
                out: Epilogue<Self>,
                c: *mut Self,
                rsc: isize,
                csc: isize,
            ) {
                assert_eq!(rsc, 1, "the output of gemm must be column-major");
                let (a, b) =
                    (Operand { ptr: a, rs: rsa, cs: csa }, Operand { ptr: b, rs: rsb, cs: csb });
                // SAFETY: forwarded from the caller's contract.
                unsafe { $gemm(m, k, n, alpha, a, b, out, c, csc as usize) }
            }
        }
    };
}

impl_real!(
    f32,
    super::gemm::gemm_f32,
    super::fast_f32::exp,
    super::fast_f32::tanh,
    super::fast_f32::ln_1p
);
impl_real!(f64, super::gemm::gemm_f64, f64::exp, f64::tanh, f64::ln_1p);

/// `x` as an f32 slice when `T` is f32 (to call the vectorised kernels).
pub(crate) fn as_f32<T: Scalar>(x: &[T]) -> Option<&[f32]> {
    if std::any::TypeId::of::<T>() == std::any::TypeId::of::<f32>() {
        // SAFETY: T is f32, so the slice has that type.
        Some(unsafe { &*(x as *const [T] as *const [f32]) })
    } else {
        None
    }
}

/// `x` as a mutable f32 slice when `T` is f32.
pub(crate) fn as_f32_mut<T: Scalar>(x: &mut [T]) -> Option<&mut [f32]> {
    if std::any::TypeId::of::<T>() == std::any::TypeId::of::<f32>() {
        // SAFETY: T is f32, so the slice has that type.
        Some(unsafe { &mut *(x as *mut [T] as *mut [f32]) })
    } else {
        None
    }
}

/// A read-only `rows × cols` matrix over a slice: element `(i, j)` is `data[i·rs + j·cs]`.
#[derive(Clone, Copy, Debug)]
pub struct Mat<'a, T> {
    data: &'a [T],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a, T: Scalar> Mat<'a, T> {
    /// Column-major `rows × cols` (column `j` is `data[j·rows..(j+1)·rows]`).
    ///
    /// # Panics
    /// If `data` is shorter than `rows · cols`.
    pub fn col_major(data: &'a [T], rows: usize, cols: usize) -> Self {
        assert!(
            data.len() >= rows * cols,
            "matrix {rows}x{cols} needs {} values, got {}",
            rows * cols,
            data.len()
        );
        Self { data, rows, cols, rs: 1, cs: rows }
    }

    /// The transpose, as a view.
    pub fn t(self) -> Self {
        Self { data: self.data, rows: self.cols, cols: self.rows, rs: self.cs, cs: self.rs }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Element `(i, j)`.
    pub fn at(&self, i: usize, j: usize) -> T {
        self.data[i * self.rs + j * self.cs]
    }
}

/// A writable column-major `rows × cols` matrix over a slice.
#[derive(Debug)]
pub struct MatMut<'a, T> {
    data: &'a mut [T],
    rows: usize,
    cols: usize,
}

impl<'a, T: Scalar> MatMut<'a, T> {
    /// Column-major `rows × cols` over the first `rows · cols` values of `data`.
    ///
    /// # Panics
    /// If `data` is shorter than `rows · cols`.
    pub fn col_major(data: &'a mut [T], rows: usize, cols: usize) -> Self {
        assert!(
            data.len() >= rows * cols,
            "matrix {rows}x{cols} needs {} values, got {}",
            rows * cols,
            data.len()
        );
        Self { data, rows, cols }
    }
}

/// `c = alpha · a · b + beta · c`. With `beta = 0`, `c` is not read (NaN-safe).
///
/// # Panics
/// If the shapes do not match.
pub fn gemm<T: Scalar>(alpha: T, a: Mat<'_, T>, b: Mat<'_, T>, beta: T, c: &mut MatMut<'_, T>) {
    product(alpha, a, b, beta, None, Fused::None, c)
}

/// `c = a · b + bias 1ᵀ`: the bias of each row added in the product's last step, so a layer's
/// `W x + b` makes one pass over its output.
///
/// # Panics
/// If the shapes do not match or `bias` has fewer than `c`'s rows.
pub fn gemm_bias<T: Scalar>(a: Mat<'_, T>, b: Mat<'_, T>, bias: &[T], c: &mut MatMut<'_, T>) {
    product(T::one(), a, b, T::zero(), Some(bias), Fused::None, c)
}

/// An element-wise step fused into a product's store (see [`product`]).
pub(crate) enum Fused<'a, T> {
    /// None.
    None,
    /// `c ← f(c)`.
    Apply(Activation),
    /// `c ← f(z)` and `s ← f'(z)` for the sum `z` (`s` laid out like `c`).
    WithSlope(Activation, &'a mut [T]),
    /// `c ← c · f'(z)` given `y = f(z)` and, if the activation
    /// [needs it](Activation::needs_slope), the kept slope `s` (laid out like `c`; otherwise
    /// not read and may be empty).
    Slope(Activation, &'a [T], &'a [T]),
    /// As `Slope`, with the kept slope read from `c` itself, each element just before it is
    /// overwritten: a layer's delta written over its slope, so a training step keeps one
    /// buffer per layer fewer in cache. Only for products at most
    /// [`SINGLE_PASS_DEPTH`](super::gemm::SINGLE_PASS_DEPTH) deep (deeper ones store partial
    /// sums in `c` before the last pass reads it); the activation must keep a slope.
    SlopeInPlace(Activation, &'a [T]),
    /// Adam's step of the parameters `p` (laid out like `c`) along the sum, which is not
    /// stored (`c` is left unspecified): the step consumes the gradient.
    Adam(&'a mut [T], FusedAdam<'a, T>),
}

/// `c = alpha · a · b + beta · c (+ bias per row)`, then the fused step, in one pass over `c`.
///
/// # Panics
/// If the shapes do not match, or `bias` or a fused matrix is too short.
pub(crate) fn product<T: Scalar>(
    alpha: T,
    a: Mat<'_, T>,
    b: Mat<'_, T>,
    beta: T,
    bias: Option<&[T]>,
    fused: Fused<'_, T>,
    c: &mut MatMut<'_, T>,
) {
    assert_eq!(
        a.cols, b.rows,
        "gemm: inner dimensions {}x{} · {}x{}",
        a.rows, a.cols, b.rows, b.cols
    );
    assert_eq!(
        (a.rows, b.cols),
        (c.rows, c.cols),
        "gemm: output {}x{} for {}x{} · {}x{}",
        c.rows,
        c.cols,
        a.rows,
        a.cols,
        b.rows,
        b.cols
    );
    if let Some(bias) = bias {
        assert!(bias.len() >= c.rows, "gemm: {} rows, {} biases", c.rows, bias.len());
    }
    if c.rows == 0 || c.cols == 0 {
        return;
    }
    let len = c.rows * c.cols;
    let adam_step;
    let pointwise = match fused {
        Fused::None => Pointwise::None,
        Fused::Apply(f) => Pointwise::Apply(f),
        Fused::WithSlope(f, s) => {
            assert!(s.len() >= len, "gemm: slopes need {len} values, got {}", s.len());
            Pointwise::WithSlope(f, s.as_mut_ptr())
        }
        Fused::Slope(f, y, s) => {
            let s = if f.needs_slope() { s } else { y };
            assert!(
                y.len() >= len && s.len() >= len,
                "gemm: the derivative needs {len} outputs and slopes, got {} and {}",
                y.len(),
                s.len()
            );
            Pointwise::Slope(f, y.as_ptr(), s.as_ptr())
        }
        Fused::SlopeInPlace(f, y) => {
            assert!(
                f.needs_slope() && a.cols <= super::gemm::SINGLE_PASS_DEPTH,
                "gemm: an in-place slope needs an activation that keeps one ({f:?}) and a \
                 product at most {} deep (got {})",
                super::gemm::SINGLE_PASS_DEPTH,
                a.cols
            );
            assert!(y.len() >= len, "gemm: the derivative needs {len} outputs, got {}", y.len());
            Pointwise::Slope(f, y.as_ptr(), c.data.as_ptr())
        }
        Fused::Adam(p, FusedAdam { m, v, step }) => {
            assert!(
                p.len() >= len && m.len() >= len && v.len() >= len,
                "gemm: Adam's step needs {len} parameters and moments, got {} / {} / {}",
                p.len(),
                m.len(),
                v.len()
            );
            adam_step = step;
            let step = &adam_step as *const AdamStep<T>;
            Pointwise::Adam(AdamTile {
                p: p.as_mut_ptr(),
                m: m.as_mut_ptr(),
                v: v.as_mut_ptr(),
                step,
            })
        }
    };
    let out = Epilogue { beta, bias: bias.map_or(std::ptr::null(), |b| b.as_ptr()), pointwise };
    // SAFETY: the constructors checked that every (i, j) inside the shapes is in bounds; `c` is
    // borrowed mutably, so it cannot alias `a` or `b` (nor can the fused `s`, or Adam's `p`, `m`
    // and `v`); the bias and the fused matrices have enough values (checked above) and share
    // `c`'s column stride. An in-place slope is `c` itself: one pass (checked above), so each
    // element is read by its own store before that store writes it, and by no other.
    unsafe {
        T::gemm_raw(
            a.rows,
            a.cols,
            b.cols,
            alpha,
            a.data.as_ptr(),
            a.rs as isize,
            a.cs as isize,
            b.data.as_ptr(),
            b.rs as isize,
            b.cs as isize,
            out,
            c.data.as_mut_ptr(),
            1,
            c.rows as isize,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gemm_with_transposed_views_matches_the_definition() {
        // a: 3x2, b: 3x4 -> a^T b: 2x4
        let a: Vec<f64> = (0..6).map(|i| i as f64 + 1.0).collect();
        let b: Vec<f64> = (0..12).map(|i| (i as f64) * 0.5 - 2.0).collect();
        let (am, bm) = (Mat::col_major(&a, 3, 2), Mat::col_major(&b, 3, 4));
        let mut c = vec![1.0; 8];
        gemm(2.0, am.t(), bm, 0.5, &mut MatMut::col_major(&mut c, 2, 4));
        for i in 0..2 {
            for j in 0..4 {
                let dot: f64 = (0..3).map(|k| am.at(k, i) * bm.at(k, j)).sum();
                assert!((c[i + 2 * j] - (2.0 * dot + 0.5)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn beta_zero_ignores_nan_in_the_output() {
        let a = [1.0f32; 4];
        let mut c = [f32::NAN; 4];
        gemm(
            1.0,
            Mat::col_major(&a, 2, 2),
            Mat::col_major(&a, 2, 2),
            0.0,
            &mut MatMut::col_major(&mut c, 2, 2),
        );
        assert_eq!(c, [2.0; 4]);
    }
}
