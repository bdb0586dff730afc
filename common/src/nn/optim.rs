//! Optimisers and parameter-vector operations on flat slices: Adam (with per-tensor L2 or
//! decoupled weight decay), plain SGD, Polyak averaging.

use std::ops::Range;

use super::Real;
use super::fast_f32;
use super::params::{ParamKind, ParamLayout};
use super::real::{as_f32, as_f32_mut};

/// Adam's hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// Decay of the first-moment average.
    pub beta1: f64,
    /// Decay of the second-moment average.
    pub beta2: f64,
    /// Added to the denominator.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { lr: 3e-4, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// Weight decay of one range of parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum WeightDecay {
    /// `g ← g + λ θ` before the Adam moments (L2 regularisation; MBPO's ensemble).
    L2(f64),
    /// `θ ← θ − lr · λ · θ` beside the Adam step (AdamW).
    Decoupled(f64),
}

/// Adam (Kingma & Ba 2015) with bias correction, over a flat parameter vector:
/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
/// `θ ← θ − (lr / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)` (PyTorch's order of operations).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Adam<T> {
    /// Hyper-parameters.
    pub config: AdamConfig,
    m: Vec<T>,
    v: Vec<T>,
    t: u64,
    decay: Vec<(Range<usize>, WeightDecay)>,
}

impl<T: Real> Adam<T> {
    /// Zero moments for `len` parameters, no weight decay.
    pub fn new(config: AdamConfig, len: usize) -> Self {
        Self { config, m: vec![T::zero(); len], v: vec![T::zero(); len], t: 0, decay: Vec::new() }
    }

    /// Adds weight decay to the weight matrices of `layout` (shifted by `offset` within the
    /// optimised vector), `decay(layer)` for each; biases are not decayed.
    pub fn with_layer_decay(
        mut self,
        layout: &ParamLayout,
        offset: usize,
        decay: impl Fn(usize) -> Option<WeightDecay>,
    ) -> Self {
        for p in layout.params() {
            if let (ParamKind::Weight, Some(layer)) = (p.kind, p.layer)
                && let Some(d) = decay(layer)
            {
                let r = p.range();
                self.decay.push((r.start + offset..r.end + offset, d));
            }
        }
        self.decay.sort_by_key(|(r, _)| r.start);
        assert!(
            self.decay.windows(2).all(|w| w[0].0.end <= w[1].0.start),
            "weight-decay ranges overlap"
        );
        self
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// One Adam step of `p` along the gradient `g`.
    ///
    /// # Panics
    /// If `p` or `g` does not have the length the optimiser was made for.
    pub fn step(&mut self, p: &mut [T], g: &[T]) {
        assert!(
            p.len() == self.m.len() && g.len() == self.m.len(),
            "Adam over {} values got p {} / g {}",
            self.m.len(),
            p.len(),
            g.len()
        );
        self.t += 1;
        let c = self.config;
        let (b1, b2) = (T::of(c.beta1), T::of(c.beta2));
        let (c1, c2) = (T::of(1.0 - c.beta1), T::of(1.0 - c.beta2));
        let bias1 = T::one() - T::of(c.beta1.powi(self.t as i32));
        let bias2_sqrt = T::of((1.0 - c.beta2.powi(self.t as i32)).sqrt());
        let step_size = T::of(c.lr) / bias1;
        let eps = T::of(c.eps);
        let n = p.len();
        let mut update = |range: Range<usize>, l2: T, decoupled: T| {
            if let (Some(p), Some(g), Some(m), Some(v)) = (
                as_f32_mut(&mut p[range.clone()]),
                as_f32(&g[range.clone()]),
                as_f32_mut(&mut self.m[range.clone()]),
                as_f32_mut(&mut self.v[range.clone()]),
            ) {
                let s = fast_f32::AdamStep {
                    beta: (c.beta1 as f32, c.beta2 as f32),
                    one_minus_beta: ((1.0 - c.beta1) as f32, (1.0 - c.beta2) as f32),
                    step_size: step_size.f64() as f32,
                    bias2_sqrt: bias2_sqrt.f64() as f32,
                    eps: c.eps as f32,
                    l2: l2.f64() as f32,
                    decoupled: decoupled.f64() as f32,
                };
                return adam_update_split(p, g, m, v, s);
            }
            for i in range {
                let gi = g[i] + l2 * p[i];
                self.m[i] = b1 * self.m[i] + c1 * gi;
                self.v[i] = b2 * self.v[i] + c2 * gi * gi;
                let denom = self.v[i].sqrt() / bias2_sqrt + eps;
                p[i] = p[i] * (T::one() - decoupled) - step_size * self.m[i] / denom;
            }
        };
        // The decayed ranges are disjoint and sorted; the gaps between them take plain Adam.
        let mut at = 0;
        for (range, d) in &self.decay {
            update(at..range.start, T::zero(), T::zero());
            match *d {
                WeightDecay::L2(l) => update(range.clone(), T::of(l), T::zero()),
                WeightDecay::Decoupled(l) => update(range.clone(), T::zero(), T::of(c.lr * l)),
            }
            at = range.end;
        }
        update(at..n, T::zero(), T::zero());
    }
}

/// [`fast_f32::adam_update`], its halves on two threads when [`super::with_gemm_threads`]
/// allows two and the range is long (element-wise, so the result is the same).
fn adam_update_split(
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    s: fast_f32::AdamStep,
) {
    const PARALLEL_MIN: usize = 1 << 16;
    if p.len() < PARALLEL_MIN || super::gemm::gemm_threads() < 2 {
        return fast_f32::adam_update(p, g, m, v, s);
    }
    let half = p.len() / 2;
    let (p0, p1) = p.split_at_mut(half);
    let (g0, g1) = g.split_at(half);
    let (m0, m1) = m.split_at_mut(half);
    let (v0, v1) = v.split_at_mut(half);
    crate::par::join(
        || fast_f32::adam_update(p0, g0, m0, v0, s),
        || fast_f32::adam_update(p1, g1, m1, v1, s),
    );
}

/// `θ ← θ − lr · g`.
pub fn sgd_step<T: Real>(p: &mut [T], g: &[T], lr: T) {
    for (p, &g) in p.iter_mut().zip(g) {
        *p -= lr * g;
    }
}

/// Polyak averaging of a target network: `θ̄ ← (1 − τ) θ̄ + τ θ`.
pub fn polyak<T: Real>(target: &mut [T], online: &[T], tau: T) {
    for (t, &o) in target.iter_mut().zip(online) {
        *t = (T::one() - tau) * *t + tau * o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_adam_steps_match_the_hand_computation() {
        // θ = [1, -2], g₁ = [0.5, -1], g₂ = [0.1, 2]; lr 0.1, β = (0.9, 0.999), ε = 1e-8.
        let cfg = AdamConfig { lr: 0.1, beta1: 0.9, beta2: 0.999, eps: 1e-8 };
        let mut adam = Adam::<f64>::new(cfg, 2);
        let mut p = vec![1.0, -2.0];
        adam.step(&mut p, &[0.5, -1.0]);
        // Step 1: m̂ = g, v̂ = g², so θ moves by lr·sign(g) (up to ε).
        let e1 = [1.0 - 0.1 * 0.5 / (0.5 + 1e-8), -2.0 + 0.1 * 1.0 / (1.0 + 1e-8)];
        assert!((p[0] - e1[0]).abs() < 1e-15 && (p[1] - e1[1]).abs() < 1e-15, "{p:?}");
        adam.step(&mut p, &[0.1, 2.0]);
        // Step 2 by hand: m = 0.9·0.05 + 0.1·g₂... written out per coordinate.
        let m = [0.9 * 0.05 + 0.1 * 0.1, 0.9 * -0.1 + 0.1 * 2.0];
        let v: [f64; 2] = [0.999 * 0.00025 + 0.001 * 0.01, 0.999 * 0.001 + 0.001 * 4.0];
        let (bc1, bc2): (f64, f64) = (1.0 - 0.81, 1.0 - 0.998001);
        for i in 0..2 {
            let expected = e1[i] - 0.1 * (m[i] / bc1) / ((v[i] / bc2).sqrt() + 1e-8);
            assert!((p[i] - expected).abs() < 1e-14, "coordinate {i}: {} vs {expected}", p[i]);
        }
        assert_eq!(adam.steps(), 2);
    }

    #[test]
    fn weight_decay_applies_to_weights_only() {
        let mut layout = ParamLayout::new();
        layout.push("w", ParamKind::Weight, &[1, 2], Some(0));
        layout.push("b", ParamKind::Bias, &[1], Some(0));
        let cfg = AdamConfig { lr: 0.1, ..AdamConfig::default() };
        let mut plain = Adam::<f64>::new(cfg, 3);
        let mut l2 =
            Adam::<f64>::new(cfg, 3).with_layer_decay(&layout, 0, |_| Some(WeightDecay::L2(0.5)));
        let mut adamw = Adam::<f64>::new(cfg, 3)
            .with_layer_decay(&layout, 0, |_| Some(WeightDecay::Decoupled(0.5)));
        let (mut a, mut b, mut c) = (vec![1.0, 2.0, 3.0], vec![1.0, 2.0, 3.0], vec![1.0, 2.0, 3.0]);
        let g = [0.0, 0.0, 0.0];
        plain.step(&mut a, &g);
        l2.step(&mut b, &g);
        adamw.step(&mut c, &g);
        assert_eq!(a, vec![1.0, 2.0, 3.0], "no gradient, no decay: no move");
        assert!(b[0] < 1.0 && b[1] < 2.0 && b[2] == 3.0, "{b:?}");
        assert!((c[0] - 0.95).abs() < 1e-12 && (c[1] - 1.9).abs() < 1e-12 && c[2] == 3.0, "{c:?}");
    }

    #[test]
    fn polyak_and_sgd() {
        let mut t = vec![1.0f32, 2.0];
        polyak(&mut t, &[3.0, 4.0], 0.25);
        assert_eq!(t, vec![1.5, 2.5]);
        sgd_step(&mut t, &[1.0, -2.0], 0.5);
        assert_eq!(t, vec![1.0, 3.5]);
    }
}
