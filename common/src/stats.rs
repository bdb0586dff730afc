//! Order statistics of metric rows: NumPy's linear-interpolation quantiles.

/// The `q` point (0 ≤ q ≤ 1) of sorted values, interpolating linearly between neighbours
/// (NumPy's default); NaN for no values.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => {
            let at = q * (n - 1) as f64;
            let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
            sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
        }
    }
}

/// Sorts `values` (ascending, NaN last) and gives its median.
pub fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    quantile(values, 0.5)
}

/// The 25 %, 50 % and 75 % points of `values`, sorted into `scratch` (reused).
pub fn quartiles(values: impl IntoIterator<Item = f64>, scratch: &mut Vec<f64>) -> [f64; 3] {
    scratch.clear();
    scratch.extend(values);
    scratch.sort_by(f64::total_cmp);
    [0.25, 0.5, 0.75].map(|q| quantile(scratch, q))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_as_numpy() {
        let v = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.25), 1.75);
        assert_eq!(quantile(&v, 1.0), 8.0);
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(quartiles([8.0, 1.0, 4.0, 2.0], &mut Vec::new()), [1.75, 3.0, 5.0]);
    }
}
