//! Tanh-squashed diagonal Gaussian policy head (SAC), with a temperature factor for the explore
//! policy π_e.
//!
//! Raw output per sample: `[μ (A), ρ (A)]`; `log σ = clamp(ρ, LOG_STD_MIN, LOG_STD_MAX)`.
//! With noise `ε ~ N(0, I)` held fixed (the reparameterisation) and temperature factor `λ`
//! (π_e of DESIGN.md §3 scales the pre-tanh std by `√λ`):
//! `u = μ + √λ σ ε`, `a = tanh u`,
//! `log π(a|s) = Σᵢ [−½εᵢ² − log(√λ σᵢ) − ½ log 2π − log(1 − tanh² uᵢ)]`,
//! with `log(1 − tanh² u) = 2(log 2 − u − softplus(−2u))` (stable for large |u|) — or, with a
//! `squash_epsilon` ε > 0, `log(1 − tanh² u + ε)` as Stable-Baselines3 and CleanRL compute it
//! (ε = 1e-6): the correction then stops growing once the action saturates, so a saturated
//! action costs no extra entropy and feels no pull back towards the unsaturated range.
//! The deterministic action is `tanh μ`.

use super::Real;
use super::gaussian::softplus;

/// Lower clamp of the pre-tanh log-std (SpinningUp / SB3).
pub const LOG_STD_MIN: f64 = -20.0;
/// Upper clamp of the pre-tanh log-std.
pub const LOG_STD_MAX: f64 = 2.0;

/// The head for `act_dim` actions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TanhGaussian {
    /// Number of action dimensions `A`.
    pub act_dim: usize,
    /// ε of the squashing correction `log(1 − tanh² u + ε)`; 0 for the exact correction.
    pub squash_epsilon: f64,
}

/// `log(1 − tanh² u)`, stable.
#[inline(always)]
fn log_one_minus_tanh_sq<T: Real>(u: T) -> T {
    T::of(2.0) * (T::of(std::f64::consts::LN_2) - u - softplus(T::of(-2.0) * u))
}

impl TanhGaussian {
    /// `log(1 − tanh² u [+ ε])` and its derivative in `u`, given `a = tanh u`.
    fn squash_correction<T: Real>(&self, u: T, a: T) -> (T, T) {
        if self.squash_epsilon == 0.0 {
            // d/du log(1 − tanh² u) = −2 tanh u.
            (log_one_minus_tanh_sq(u), T::of(-2.0) * a)
        } else {
            // 1 − tanh² u = sech² u = 4t / (1 + t)² with t = e^{−2|u|}: no cancellation.
            let t = (T::of(-2.0) * u.abs()).exp();
            let one_minus = T::of(4.0) * t / ((T::one() + t) * (T::one() + t));
            let eps = T::of(self.squash_epsilon);
            ((one_minus + eps).ln(), T::of(-2.0) * a * one_minus / (one_minus + eps))
        }
    }

    fn log_std<T: Real>(raw: T) -> (T, bool) {
        let (lo, hi) = (T::of(LOG_STD_MIN), T::of(LOG_STD_MAX));
        if raw < lo {
            (lo, false)
        } else if raw > hi {
            (hi, false)
        } else {
            (raw, true)
        }
    }

    /// Samples actions (`A × n`) and their log-probabilities (`n`) from raw outputs (`2A × n`)
    /// and noise `eps` (`A × n`) at temperature factor `temperature` (1 for π itself).
    pub fn sample<T: Real>(
        &self,
        raw: &[T],
        eps: &[T],
        n: usize,
        temperature: T,
        actions: &mut [T],
        log_prob: &mut [T],
    ) {
        let a_dim = self.act_dim;
        let scale = temperature.sqrt();
        let half_log_2pi = T::of(0.5 * (2.0 * std::f64::consts::PI).ln());
        for r in 0..n {
            let col = &raw[r * 2 * a_dim..(r + 1) * 2 * a_dim];
            let mut lp = T::zero();
            for i in 0..a_dim {
                let (ls, _) = Self::log_std(col[a_dim + i]);
                let e = eps[r * a_dim + i];
                let u = col[i] + scale * ls.exp() * e;
                let a = u.tanh();
                actions[r * a_dim + i] = a;
                let (correction, _) = self.squash_correction(u, a);
                lp += T::of(-0.5) * e * e - ls - scale.ln() - half_log_2pi - correction;
            }
            log_prob[r] = lp;
        }
    }

    /// The deterministic (evaluation) action `tanh μ`.
    pub fn mode<T: Real>(&self, raw: &[T], n: usize, actions: &mut [T]) {
        let a_dim = self.act_dim;
        for r in 0..n {
            for i in 0..a_dim {
                actions[r * a_dim + i] = raw[r * 2 * a_dim + i].tanh();
            }
        }
    }

    /// Given `∂L/∂a` (`A × n`) and `∂L/∂log π` (`n`) at the same `raw`, `eps`, `temperature` as
    /// [`TanhGaussian::sample`], writes `∂L/∂raw` (`2A × n`).
    #[allow(clippy::too_many_arguments)]
    pub fn backward<T: Real>(
        &self,
        raw: &[T],
        eps: &[T],
        n: usize,
        temperature: T,
        d_actions: &[T],
        d_log_prob: &[T],
        d_raw: &mut [T],
    ) {
        let a_dim = self.act_dim;
        let scale = temperature.sqrt();
        for r in 0..n {
            let col = &raw[r * 2 * a_dim..(r + 1) * 2 * a_dim];
            let out = &mut d_raw[r * 2 * a_dim..(r + 1) * 2 * a_dim];
            let gl = d_log_prob[r];
            for i in 0..a_dim {
                let (ls, free) = Self::log_std(col[a_dim + i]);
                let e = eps[r * a_dim + i];
                let std_e = scale * ls.exp() * e;
                let u = col[i] + std_e;
                let a = u.tanh();
                // ∂a/∂u = 1 − a²; ∂ log π/∂u = −∂(correction)/∂u.
                let (_, d_correction) = self.squash_correction(u, a);
                let du = d_actions[r * a_dim + i] * (T::one() - a * a) - gl * d_correction;
                out[i] = du;
                // u depends on log σ through σε; log π has −log σ directly.
                out[a_dim + i] = if free { du * std_e - gl } else { T::zero() };
            }
        }
    }
}
