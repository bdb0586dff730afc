//! Central finite differences, for checking hand-written gradients in f64.

/// `(f(x + h eᵢ) − f(x − h eᵢ)) / 2h` for every coordinate `i`.
pub fn numerical_gradient(f: &mut dyn FnMut(&[f64]) -> f64, x: &[f64], h: f64) -> Vec<f64> {
    let mut x = x.to_vec();
    (0..x.len())
        .map(|i| {
            let orig = x[i];
            x[i] = orig + h;
            let plus = f(&x);
            x[i] = orig - h;
            let minus = f(&x);
            x[i] = orig;
            (plus - minus) / (2.0 * h)
        })
        .collect()
}

/// `‖a − b‖ / max(‖a‖ + ‖b‖, tiny)`: 0 for equal vectors, 1 for opposite ones.
pub fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "gradients of different lengths");
    let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let norm: f64 =
        a.iter().map(|x| x * x).sum::<f64>().sqrt() + b.iter().map(|x| x * x).sum::<f64>().sqrt();
    diff / norm.max(1e-300)
}

/// Panics unless the analytic gradient matches central differences of `f` at `x` to a
/// relative error of `tol`; returns the error.
pub fn assert_gradient(
    what: &str,
    f: &mut dyn FnMut(&[f64]) -> f64,
    x: &[f64],
    analytic: &[f64],
    tol: f64,
) -> f64 {
    let numeric = numerical_gradient(f, x, 1e-6);
    let err = relative_error(analytic, &numeric);
    assert!(
        err <= tol && analytic.iter().any(|g| *g != 0.0),
        "{what}: relative error {err:.3e} > {tol:e} (or an all-zero gradient)\nanalytic {analytic:?}\nnumeric  {numeric:?}"
    );
    err
}
