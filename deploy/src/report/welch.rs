//! Welch's t-test of two algorithms' final performance over seeds: the test the Results use
//! to say whether one beats the other at this budget.

use statrs::distribution::{ContinuousCDF, StudentsT};

use super::table::mean_std;

/// Welch's unequal-variance t-test of `a` against `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Welch {
    /// `mean(a) − mean(b)`.
    pub difference: f64,
    /// `difference / √(s_a²/n_a + s_b²/n_b)`.
    pub t: f64,
    /// The Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// The two-sided p-value.
    pub p: f64,
}

/// The test of `a` against `b`; `None` unless both have two values or more and some spread.
pub(crate) fn welch(a: &[f64], b: &[f64]) -> Option<Welch> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let ((mean_a, std_a), (mean_b, std_b)) = (mean_std(a), mean_std(b));
    let (se_a, se_b) = (std_a.powi(2) / a.len() as f64, std_b.powi(2) / b.len() as f64);
    let se = se_a + se_b;
    if se <= 0.0 || !se.is_finite() {
        return None;
    }
    let difference = mean_a - mean_b;
    let t = difference / se.sqrt();
    let df =
        se.powi(2) / (se_a.powi(2) / (a.len() - 1) as f64 + se_b.powi(2) / (b.len() - 1) as f64);
    let p = 2.0 * StudentsT::new(0.0, 1.0, df).ok()?.sf(t.abs());
    Some(Welch { difference, t, df, p })
}

#[cfg(test)]
mod tests {
    use super::welch;

    #[test]
    fn the_statistic_the_degrees_of_freedom_and_the_p_value_are_welchs() {
        // By hand: s² = 5/3 and 10, t = −3.5/√(5/12 + 2), ν = (29/12)² / ((5/12)²/3 + 2²/4);
        // p by integrating Student's density numerically.
        let w = welch(&[1.0, 2.0, 3.0, 4.0], &[2.0, 4.0, 6.0, 8.0, 10.0]).unwrap();
        assert!((w.difference + 3.5).abs() < 1e-12);
        assert!((w.t + 2.251_436_323_159_369_5).abs() < 1e-12, "{w:?}");
        assert!((w.df - 5.520_787_746_170_677).abs() < 1e-9, "{w:?}");
        assert!((w.p - 0.069_133_593).abs() < 1e-6, "{w:?}");
        // Swapped: the same test with the sign of the difference turned.
        let back = welch(&[2.0, 4.0, 6.0, 8.0, 10.0], &[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!((back.t, back.p), (-w.t, w.p));
    }

    #[test]
    fn one_seed_or_no_spread_gives_no_test() {
        assert_eq!(welch(&[1.0], &[1.0, 2.0]), None);
        assert_eq!(welch(&[3.0, 3.0], &[5.0, 5.0]), None);
    }
}
