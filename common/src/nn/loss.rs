//! Regression losses with their gradients.
//!
//! Each returns the loss and writes `∂loss/∂prediction` (already divided by the batch, so a
//! backward pass of it gives the gradient of the mean).

use super::Scalar;
use super::fast_f32;
use super::scalar::{as_f32, as_f32_mut};

/// Mean squared error `(1/N) Σ (ŷ − y)²` over all `N` values; `grad = 2(ŷ − y)/N`.
pub fn mse<T: Scalar>(pred: &[T], target: &[T], grad: &mut [T]) -> T {
    let n = T::of(pred.len() as f64);
    let mut loss = T::zero();
    for ((g, &p), &t) in grad.iter_mut().zip(pred).zip(target) {
        let e = p - t;
        loss += e * e;
        *g = T::of(2.0) * e / n;
    }
    loss / n
}

/// Gaussian negative log-likelihood without constants, as PETS/MBPO train ensembles:
/// `(1/N) Σ [(μ − y)² e^{−logvar} + logvar]` over all `N` values. Writes `∂/∂μ` and
/// `∂/∂logvar`.
pub fn gaussian_nll<T: Scalar>(
    mean: &[T],
    logvar: &[T],
    target: &[T],
    grad_mean: &mut [T],
    grad_logvar: &mut [T],
) -> T {
    if let (Some(m), Some(lv), Some(t), Some(gm), Some(gl)) = (
        as_f32(mean),
        as_f32(logvar),
        as_f32(target),
        as_f32_mut(grad_mean),
        as_f32_mut(grad_logvar),
    ) {
        return T::of(fast_f32::gaussian_nll(m, lv, t, gm, gl) as f64);
    }
    let n = T::of(mean.len() as f64);
    let mut loss = T::zero();
    for i in 0..mean.len() {
        let e = mean[i] - target[i];
        let inv_var = (-logvar[i]).fast_exp();
        loss += e * e * inv_var + logvar[i];
        grad_mean[i] = T::of(2.0) * e * inv_var / n;
        grad_logvar[i] = (T::one() - e * e * inv_var) / n;
    }
    loss / n
}
