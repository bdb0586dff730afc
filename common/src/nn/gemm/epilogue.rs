//! What a micro-kernel does at its store: `β` and the row bias on the first slab, and on the
//! last a [`Pointwise`] step (an activation or its derivative, or an Adam step on the result).

use super::*;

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

impl<T: Scalar> Epilogue<T> {
    /// The epilogue of the tile whose origin is row `row`, element `offset` of `C`.
    ///
    /// # Safety
    /// The shifted pointers stay inside their matrices (the tile lies inside `C`).
    pub(super) unsafe fn at(self, row: usize, offset: usize) -> Self {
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
/// from `c`'s own element ([`Fused::SlopeInPlace`](crate::nn::scalar::Fused)).
///
/// # Safety
/// `c` is the tile's origin and `c + at` is inside it; a non-null `out.bias` holds at least
/// `i + 1` values; `out.pointwise`'s matrices hold the element `at`.
#[inline(always)]
pub(crate) unsafe fn update<T: Scalar>(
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
