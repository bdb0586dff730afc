//! Gaussian output head with soft-bounded log-variance (PETS/MBPO ensembles).
//!
//! A network's raw output per sample is `[μ (D), ρ (D)]`. The log-variance is squashed between
//! learned bounds with softplus, which keeps gradients alive near the bounds:
//! `ℓ₁ = max − softplus(max − ρ)`, `logvar = min + softplus(ℓ₁ − min)`.
//! The bounds start at `max = 0.5`, `min = −10` and are trained with the penalty
//! `c · (Σ max − Σ min)` ([`GaussianHead::bound_penalty`]), which pulls them towards the data.

use super::Scalar;
use super::activation::sigmoid;
use super::params::{ParamKind, ParamLayout};
use super::scalar::{as_f32, as_f32_mut};

/// `softplus(x) = ln(1 + eˣ)`, stable for large |x|.
#[inline(always)]
pub fn softplus<T: Scalar>(x: T) -> T {
    if x > T::of(20.0) { x } else { x.fast_exp().fast_ln_1p() }
}

/// The head: dimension `D` and where its learned bounds sit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GaussianHead {
    /// Output dimension `D`.
    pub dim: usize,
    /// Offset of `max` (D values).
    pub max: usize,
    /// Offset of `min` (D values).
    pub min: usize,
}

impl GaussianHead {
    /// Initial upper bound of the log-variance.
    pub const INIT_MAX: f64 = 0.5;
    /// Initial lower bound of the log-variance.
    pub const INIT_MIN: f64 = -10.0;

    /// Adds `max_logvar` and `min_logvar` to `layout`.
    pub fn new(layout: &mut ParamLayout, dim: usize) -> Self {
        let max = layout.push("max_logvar", ParamKind::Other, &[dim], None);
        let min = layout.push("min_logvar", ParamKind::Other, &[dim], None);
        Self { dim, max, min }
    }

    /// Sets the bounds to their initial values.
    pub fn init<T: Scalar>(&self, p: &mut [T]) {
        p[self.max..self.max + self.dim].fill(T::of(Self::INIT_MAX));
        p[self.min..self.min + self.dim].fill(T::of(Self::INIT_MIN));
    }

    /// Splits raw outputs (`2D × n`) into `mean` and bounded `logvar` (each `D × n`).
    pub fn forward<T: Scalar>(
        &self,
        p: &[T],
        raw: &[T],
        n: usize,
        mean: &mut [T],
        logvar: &mut [T],
    ) {
        let d = self.dim;
        if let (true, Some(p), Some(raw), Some(mean), Some(logvar)) = (
            d <= kernels::HEAD_MAX_DIM,
            as_f32(p),
            as_f32(raw),
            as_f32_mut(mean),
            as_f32_mut(logvar),
        ) {
            let (max, min) = (&p[self.max..self.max + d], &p[self.min..self.min + d]);
            let (raw, mean, logvar) = (&raw[..2 * d * n], &mut mean[..d * n], &mut logvar[..d * n]);
            return kernels::head_forward(max, min, raw, mean, logvar);
        }
        let (max, min) = (&p[self.max..self.max + d], &p[self.min..self.min + d]);
        for r in 0..n {
            let col = &raw[r * 2 * d..(r + 1) * 2 * d];
            mean[r * d..(r + 1) * d].copy_from_slice(&col[..d]);
            for i in 0..d {
                let l1 = max[i] - softplus(max[i] - col[d + i]);
                logvar[r * d + i] = min[i] + softplus(l1 - min[i]);
            }
        }
    }

    /// Given `∂L/∂mean` and `∂L/∂logvar`, writes `∂L/∂raw` and the bounds'
    /// gradients into `g`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        raw: &[T],
        n: usize,
        d_mean: &[T],
        d_logvar: &[T],
        g: &mut [T],
        d_raw: &mut [T],
    ) {
        let d = self.dim;
        g[self.max..self.max + d].fill(T::zero());
        g[self.min..self.min + d].fill(T::zero());
        if let (true, Some(p), Some(raw), Some(dm), Some(dl), Some(g), Some(d_raw)) = (
            self.min == self.max + d && d <= kernels::HEAD_MAX_DIM,
            as_f32(p),
            as_f32(raw),
            as_f32(d_mean),
            as_f32(d_logvar),
            as_f32_mut(g),
            as_f32_mut(d_raw),
        ) {
            let (max, min) = (&p[self.max..self.max + d], &p[self.min..self.min + d]);
            // max and min are adjacent in the layout (see `new`): split the gradient there.
            let (g_max, g_min) = g[self.max..self.min + d].split_at_mut(d);
            let (raw, dm, dl, d_raw) =
                (&raw[..2 * d * n], &dm[..d * n], &dl[..d * n], &mut d_raw[..2 * d * n]);
            return kernels::head_backward(max, min, raw, dm, dl, d_raw, g_max, g_min);
        }
        for r in 0..n {
            let col = &raw[r * 2 * d..(r + 1) * 2 * d];
            let out = &mut d_raw[r * 2 * d..(r + 1) * 2 * d];
            out[..d].copy_from_slice(&d_mean[r * d..(r + 1) * d]);
            for i in 0..d {
                let (max, min) = (p[self.max + i], p[self.min + i]);
                let s_upper = sigmoid(max - col[d + i]);
                let l1 = max - softplus(max - col[d + i]);
                let s_lower = sigmoid(l1 - min);
                let gl = d_logvar[r * d + i];
                out[d + i] = gl * s_lower * s_upper;
                g[self.max + i] += gl * s_lower * (T::one() - s_upper);
                g[self.min + i] += gl * (T::one() - s_lower);
            }
        }
    }

    /// `coef · (Σ max − Σ min)`, its gradient added into `g` (after the backward pass, which
    /// writes the bounds' gradients).
    pub fn bound_penalty<T: Scalar>(&self, p: &[T], coef: T, g: &mut [T]) -> T {
        let mut sum = T::zero();
        for i in 0..self.dim {
            sum += p[self.max + i] - p[self.min + i];
            g[self.max + i] += coef;
            g[self.min + i] -= coef;
        }
        coef * sum
    }
}

/// The f32 bounded log-variance of the head, one kernel over every sample (built as
/// [`super::fast_f32`]'s kernels are: the same bits on every CPU).
mod kernels {
    use super::super::fast_f32::{kernel, sigmoid, sigmoid_softplus, softplus};

    /// Columns the head kernels process at once: with the bounds repeated this many times, a
    /// block of `D × COLUMNS` log-variances is one contiguous run (no length-`D` inner loop with a
    /// scalar tail per sample).
    const COLUMNS: usize = 16;
    /// The largest `D × COLUMNS` the stack buffers hold; wider heads go column by column.
    const SPAN: usize = 1024;
    /// The widest head the kernels take ([`super::GaussianHead`] falls back to its generic code
    /// beyond).
    pub(super) const HEAD_MAX_DIM: usize = SPAN;

    kernel!(
        /// The Gaussian head's bounded log-variance for every sample (see [`super::GaussianHead`]):
        /// per column `r` and dimension `i`, `ℓ₁ = max − softplus(max − ρ)`,
        /// `logvar = min + softplus(ℓ₁ − min)`, with `ρ = raw[r·2D + D + i]`.
        head_forward(max: &[f32], min: &[f32], raw: &[f32], mean: &mut [f32], logvar: &mut [f32]) {
            let d = max.len();
            let block = if d * COLUMNS <= SPAN { COLUMNS } else { 1 };
            let (mut max_rep, mut min_rep) = ([0.0f32; SPAN], [0.0f32; SPAN]);
            for c in 0..block {
                max_rep[c * d..(c + 1) * d].copy_from_slice(max);
                min_rep[c * d..(c + 1) * d].copy_from_slice(min);
            }
            let n = raw.len() / (2 * d);
            for start in (0..n).step_by(block) {
                let cols = block.min(n - start);
                for c in start..start + cols {
                    let col = &raw[c * 2 * d..(c + 1) * 2 * d];
                    for (m, &x) in mean[c * d..(c + 1) * d].iter_mut().zip(&col[..d]) {
                        *m = x;
                    }
                    for (l, &x) in logvar[c * d..(c + 1) * d].iter_mut().zip(&col[d..]) {
                        *l = x;
                    }
                }
                let run = &mut logvar[start * d..(start + cols) * d];
                for ((lv, &mx), &mn) in run.iter_mut().zip(&max_rep[..]).zip(&min_rep[..]) {
                    let l1 = mx - softplus(mx - *lv);
                    *lv = mn + softplus(l1 - mn);
                }
            }
        }
    );

    kernel!(
        /// The head's backward pass (see [`super::GaussianHead::backward`]): writes `∂L/∂raw` and
        /// adds the bounds' gradients into `g_max`, `g_min`.
        head_backward(max: &[f32], min: &[f32], raw: &[f32], d_mean: &[f32], d_logvar: &[f32], d_raw: &mut [f32], g_max: &mut [f32], g_min: &mut [f32]) {
            let d = max.len();
            let block = if d * COLUMNS <= SPAN { COLUMNS } else { 1 };
            let (mut max_rep, mut min_rep) = ([0.0f32; SPAN], [0.0f32; SPAN]);
            let (mut gx_rep, mut gn_rep) = ([0.0f32; SPAN], [0.0f32; SPAN]);
            for c in 0..block {
                max_rep[c * d..(c + 1) * d].copy_from_slice(max);
                min_rep[c * d..(c + 1) * d].copy_from_slice(min);
            }
            let (mut rho, mut d_rho) = ([0.0f32; SPAN], [0.0f32; SPAN]);
            let n = raw.len() / (2 * d);
            for start in (0..n).step_by(block) {
                let cols = block.min(n - start);
                for (k, c) in (start..start + cols).enumerate() {
                    let col = &raw[c * 2 * d..(c + 1) * 2 * d];
                    for (r, &x) in rho[k * d..(k + 1) * d].iter_mut().zip(&col[d..]) {
                        *r = x;
                    }
                }
                let len = cols * d;
                let dl = &d_logvar[start * d..start * d + len];
                let lanes = rho[..len].iter().zip(dl).zip(&max_rep[..len]).zip(&min_rep[..len]);
                let outs = d_rho[..len].iter_mut().zip(gx_rep[..len].iter_mut()).zip(gn_rep[..len].iter_mut());
                for ((((&rho, &dl), &mx), &mn), ((o, gx), gn)) in lanes.zip(outs) {
                    let (s_upper, sp_upper) = sigmoid_softplus(mx - rho);
                    let s_lower = sigmoid(mx - sp_upper - mn);
                    *o = dl * s_lower * s_upper;
                    *gx += dl * s_lower * (1.0 - s_upper);
                    *gn += dl * (1.0 - s_lower);
                }
                for (k, c) in (start..start + cols).enumerate() {
                    let out = &mut d_raw[c * 2 * d..(c + 1) * 2 * d];
                    let (out_mu, out_rho) = out.split_at_mut(d);
                    for (o, &x) in out_mu.iter_mut().zip(&d_mean[c * d..(c + 1) * d]) {
                        *o = x;
                    }
                    for (o, &x) in out_rho.iter_mut().zip(&d_rho[k * d..(k + 1) * d]) {
                        *o = x;
                    }
                }
            }
            for c in 0..block {
                for i in 0..d {
                    g_max[i] += gx_rep[c * d + i];
                    g_min[i] += gn_rep[c * d + i];
                }
            }
        }
    );
}
