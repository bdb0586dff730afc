//! Tanh-squashed diagonal Gaussian policy head (SAC), with a temperature factor for the explore
//! policy π_e.
//!
//! Raw output per sample: `[μ (A), ρ (A)]`; `log σ = clamp(ρ, LOG_STD_MIN, LOG_STD_MAX)`.
//! With noise `ε ~ N(0, I)` held fixed (the reparameterisation) and temperature factor `λ`
//! (π_e of docs/design.md §3 scales the pre-tanh std by `√λ`):
//! `u = μ + √λ σ ε`, `a = tanh u`,
//! `log π(a|s) = Σᵢ [−½εᵢ² − log(√λ σᵢ) − ½ log 2π − log(1 − tanh² uᵢ)]`,
//! with `log(1 − tanh² u) = 2(log 2 − u − softplus(−2u))` (stable for large |u|) — or, with a
//! `squash_epsilon` ε > 0, `log(1 − tanh² u + ε)` as Stable-Baselines3 and CleanRL compute it
//! (ε = 1e-6): the correction then stops growing once the action saturates, so a saturated
//! action costs no extra entropy and feels no pull back towards the unsaturated range.
//! The deterministic action is `tanh μ`.
//!
//! Sampling, log π and their backward pass run in f64 whatever the networks' scalar `T` is: the
//! inputs are widened and only the outputs rounded to `T`. This is O(n·A) work (768 values for a
//! batch of 256 with 3 actions), nothing next to the networks' products. With this head in f32,
//! SAC on Hopper-v5 (10 000 random steps) ended every one of 10 seeds below 1010 at 100 000 env
//! steps; with it in f64, 9 of the same 10 seeds ended higher. With 1000 random steps (the `fast`
//! preset) the f64 head ended higher on only 3 of 6 seeds (README, "SAC on Hopper-v5"): the
//! effect depends on the setting, its mechanism is not known. For `T = f64` the arithmetic is the
//! generic code's, bit for bit.

use super::Scalar;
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

/// One draw `u = μ + √λ σ ε`, `a = tanh u` of one action dimension, with what its gradient needs.
struct Draw {
    /// `log σ`, clamped.
    log_std: f64,
    /// Whether `ρ` lay inside the clamp (so `log σ` passes a gradient).
    free: bool,
    /// `√λ σ ε`.
    std_e: f64,
    /// The pre-tanh sample.
    u: f64,
    /// The action `tanh u`.
    a: f64,
}

/// `log(1 − tanh² u)`, stable.
#[inline(always)]
fn log_one_minus_tanh_sq(u: f64) -> f64 {
    2.0 * (std::f64::consts::LN_2 - u - softplus(-2.0 * u))
}

impl TanhGaussian {
    /// `log(1 − tanh² u [+ ε])` and its derivative in `u`, given `a = tanh u`.
    fn squash_correction(&self, u: f64, a: f64) -> (f64, f64) {
        if self.squash_epsilon == 0.0 {
            // d/du log(1 − tanh² u) = −2 tanh u.
            (log_one_minus_tanh_sq(u), -2.0 * a)
        } else {
            // 1 − tanh² u = sech² u = 4t / (1 + t)² with t = e^{−2|u|}: no cancellation.
            let t = (-2.0 * u.abs()).exp();
            let one_minus = 4.0 * t / ((1.0 + t) * (1.0 + t));
            let eps = self.squash_epsilon;
            ((one_minus + eps).ln(), -2.0 * a * one_minus / (one_minus + eps))
        }
    }

    /// `log σ = clamp(ρ)`, and whether ρ lies inside the clamp (passes a gradient).
    fn log_std(raw: f64) -> (f64, bool) {
        if raw < LOG_STD_MIN {
            (LOG_STD_MIN, false)
        } else if raw > LOG_STD_MAX {
            (LOG_STD_MAX, false)
        } else {
            (raw, true)
        }
    }

    /// One reparameterised draw from raw `μ`, `ρ` and noise `e` at noise scale `scale = √λ`.
    /// Sampling and the backward pass both call this, so the backward pass differentiates
    /// exactly the draw that sampling made.
    fn draw(mu: f64, rho: f64, e: f64, scale: f64) -> Draw {
        let (log_std, free) = Self::log_std(rho);
        let std_e = scale * log_std.exp() * e;
        let u = mu + std_e;
        Draw { log_std, free, std_e, u, a: u.tanh() }
    }

    /// Samples actions (`A × n`) and their log-probabilities (`n`) from raw outputs (`2A × n`)
    /// and noise `eps` (`A × n`) at temperature factor `temperature` (1 for π itself), in f64.
    pub fn sample<T: Scalar>(
        &self,
        raw: &[T],
        eps: &[T],
        n: usize,
        temperature: T,
        actions: &mut [T],
        log_prob: &mut [T],
    ) {
        let a_dim = self.act_dim;
        let scale = temperature.f64().sqrt();
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        for r in 0..n {
            let col = &raw[r * 2 * a_dim..(r + 1) * 2 * a_dim];
            let mut lp = 0.0;
            for i in 0..a_dim {
                let e = eps[r * a_dim + i].f64();
                let d = Self::draw(col[i].f64(), col[a_dim + i].f64(), e, scale);
                actions[r * a_dim + i] = T::of(d.a);
                let (correction, _) = self.squash_correction(d.u, d.a);
                lp += -0.5 * e * e - d.log_std - scale.ln() - half_log_2pi - correction;
            }
            log_prob[r] = T::of(lp);
        }
    }

    /// The deterministic (evaluation) action `tanh μ`.
    pub fn mode<T: Scalar>(&self, raw: &[T], n: usize, actions: &mut [T]) {
        let a_dim = self.act_dim;
        for r in 0..n {
            for i in 0..a_dim {
                actions[r * a_dim + i] = raw[r * 2 * a_dim + i].tanh();
            }
        }
    }

    /// Given `∂L/∂a` (`A × n`) and `∂L/∂log π` (`n`) at the same `raw`, `eps`, `temperature` as
    /// [`TanhGaussian::sample`], writes `∂L/∂raw` (`2A × n`), computed in f64.
    #[allow(clippy::too_many_arguments)]
    pub fn backward<T: Scalar>(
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
        let scale = temperature.f64().sqrt();
        for r in 0..n {
            let col = &raw[r * 2 * a_dim..(r + 1) * 2 * a_dim];
            let out = &mut d_raw[r * 2 * a_dim..(r + 1) * 2 * a_dim];
            let gl = d_log_prob[r].f64();
            for i in 0..a_dim {
                let e = eps[r * a_dim + i].f64();
                let d = Self::draw(col[i].f64(), col[a_dim + i].f64(), e, scale);
                // ∂a/∂u = 1 − a²; ∂ log π/∂u = −∂(correction)/∂u.
                let (_, d_correction) = self.squash_correction(d.u, d.a);
                let du = d_actions[r * a_dim + i].f64() * (1.0 - d.a * d.a) - gl * d_correction;
                out[i] = T::of(du);
                // u depends on log σ through σε; log π has −log σ directly.
                out[a_dim + i] = T::of(if d.free { du * d.std_e - gl } else { 0.0 });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// An f32 network's head gives exactly the f64 head's results rounded to f32.
    #[test]
    fn f32_head_is_the_f64_head_rounded() {
        let mut rng = StdRng::seed_from_u64(3);
        let (a_dim, n) = (3, 64);
        let head = TanhGaussian { act_dim: a_dim, squash_epsilon: 0.0 };
        let mut draw = |len: usize, lo: f32, hi: f32| -> Vec<f32> {
            (0..len).map(|_| rng.random_range(lo..hi)).collect()
        };
        // μ and ρ interleaved per sample; ρ beyond both clamps for some samples.
        let raw = draw(2 * a_dim * n, -25.0, 5.0);
        let (eps, d_actions, d_log_prob) =
            (draw(a_dim * n, -3.0, 3.0), draw(a_dim * n, -1.0, 1.0), draw(n, -1.0, 1.0));
        let wide = |x: &[f32]| x.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>();
        for temperature in [1.0f32, 10.0] {
            let (mut a32, mut lp32, mut d32) =
                (vec![0.0f32; a_dim * n], vec![0.0f32; n], vec![0.0f32; 2 * a_dim * n]);
            let (mut a64, mut lp64, mut d64) =
                (vec![0.0f64; a_dim * n], vec![0.0f64; n], vec![0.0f64; 2 * a_dim * n]);
            head.sample(&raw, &eps, n, temperature, &mut a32, &mut lp32);
            head.sample(&wide(&raw), &wide(&eps), n, temperature.into(), &mut a64, &mut lp64);
            head.backward(&raw, &eps, n, temperature, &d_actions, &d_log_prob, &mut d32);
            let (ta, tl) = (wide(&d_actions), wide(&d_log_prob));
            head.backward(&wide(&raw), &wide(&eps), n, temperature.into(), &ta, &tl, &mut d64);
            for (name, got, want) in
                [("actions", &a32, &a64), ("log π", &lp32, &lp64), ("∂raw", &d32, &d64)]
            {
                for (i, (&g, &w)) in got.iter().zip(want.iter()).enumerate() {
                    assert_eq!(g, w as f32, "{name}[{i}] at λ = {temperature}");
                }
            }
        }
    }
}
