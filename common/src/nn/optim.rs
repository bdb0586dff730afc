//! Optimisers and parameter-vector operations on flat slices: Adam (with per-tensor L2 or
//! decoupled weight decay), plain SGD, Polyak averaging.

use std::ops::Range;

use super::Scalar;
use super::fast_f32::kernel;
use super::params::{ParamKind, ParamLayout};
use super::scalar::{as_f32, as_f32_mut};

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
/// `θ ← θ − (lr / (1−β₁ᵗ)) · m / (√v · (1/√(1−β₂ᵗ)) + ε)` (PyTorch's formula; see
/// `AdamStep::apply` for the arithmetic).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Adam<T> {
    /// Hyper-parameters.
    pub config: AdamConfig,
    m: Vec<T>,
    v: Vec<T>,
    t: u64,
    decay: Vec<(Range<usize>, WeightDecay)>,
}

impl<T: Scalar> Adam<T> {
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

    /// Length of the optimised vector.
    pub fn len(&self) -> usize {
        self.m.len()
    }

    /// Whether the optimised vector is empty.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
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
        let n = self.m.len();
        self.begin_step().update(0..n, p, g);
    }

    /// Starts one step (the step count and bias corrections advance now) whose ranges the
    /// caller then updates, each once: [`AdamPass::update`] from a finished gradient, or fused
    /// into the product that computes a weight matrix's gradient
    /// ([`super::Mlp::backward_step`]). A step over every range gives exactly what
    /// [`Adam::step`] gives.
    pub fn begin_step(&mut self) -> AdamPass<'_, T> {
        self.t += 1;
        let c = self.config;
        let bias1 = T::one() - T::of(c.beta1.powi(self.t as i32));
        let plain = AdamStep {
            beta: (T::of(c.beta1), T::of(c.beta2)),
            one_minus_beta: (T::of(1.0 - c.beta1), T::of(1.0 - c.beta2)),
            step_size: T::of(c.lr) / bias1,
            inv_bias2_sqrt: T::of(1.0 / (1.0 - c.beta2.powi(self.t as i32)).sqrt()),
            eps: T::of(c.eps),
            l2: T::zero(),
            decoupled: T::zero(),
        };
        AdamPass { m: &mut self.m, v: &mut self.v, decay: &self.decay, plain, lr: c.lr }
    }
}

/// One Adam step in progress (see [`Adam::begin_step`]): the moments, and the step's constants.
pub struct AdamPass<'a, T> {
    m: &'a mut [T],
    v: &'a mut [T],
    decay: &'a [(Range<usize>, WeightDecay)],
    plain: AdamStep<T>,
    lr: f64,
}

/// What [`AdamPass::fused`] lends a product's store: a weight matrix's moments and its step.
pub(crate) struct FusedAdam<'a, T> {
    pub(crate) m: &'a mut [T],
    pub(crate) v: &'a mut [T],
    pub(crate) step: AdamStep<T>,
}

impl<T: Scalar> AdamPass<'_, T> {
    /// Length of the optimised vector.
    pub fn len(&self) -> usize {
        self.m.len()
    }

    /// Whether the optimised vector is empty.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// The constants for parameters under decay `d`.
    fn constants(&self, d: Option<WeightDecay>) -> AdamStep<T> {
        match d {
            None => self.plain,
            Some(WeightDecay::L2(l)) => AdamStep { l2: T::of(l), ..self.plain },
            Some(WeightDecay::Decoupled(l)) => {
                AdamStep { decoupled: T::of(self.lr * l), ..self.plain }
            }
        }
    }

    /// Steps `p[range]` along `g[range]` (`p` and `g` are the whole optimised vector).
    ///
    /// # Panics
    /// If `p` or `g` does not have the optimiser's length, or `range` reaches past it.
    pub fn update(&mut self, range: Range<usize>, p: &mut [T], g: &[T]) {
        let n = self.m.len();
        assert!(
            p.len() == n && g.len() == n && range.start <= range.end && range.end <= n,
            "Adam over {n} values got p {} / g {} / range {range:?}",
            p.len(),
            g.len()
        );
        // The decayed ranges are disjoint and sorted; the gaps between them take plain Adam.
        let mut at = range.start;
        for (r, d) in self.decay {
            let (lo, hi) = (r.start.clamp(at, range.end), r.end.clamp(at, range.end));
            self.update_uniform(at..lo, p, g, None);
            self.update_uniform(lo..hi, p, g, Some(*d));
            at = hi;
        }
        self.update_uniform(at..range.end, p, g, None);
    }

    /// `range` under one decay.
    fn update_uniform(
        &mut self,
        range: Range<usize>,
        p: &mut [T],
        g: &[T],
        d: Option<WeightDecay>,
    ) {
        if range.is_empty() {
            return;
        }
        let s = self.constants(d);
        let (p, g) = (&mut p[range.clone()], &g[range.clone()]);
        let (m, v) = (&mut self.m[range.clone()], &mut self.v[range]);
        if let (Some(p), Some(g), Some(m), Some(v)) =
            (as_f32_mut(p), as_f32(g), as_f32_mut(m), as_f32_mut(v))
        {
            return adam_update_split(p, g, m, v, s.cast());
        }
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            s.apply(p, g, m, v);
        }
    }

    /// The moments and constants of `range` (a weight matrix: it lies inside one decayed range
    /// or outside all), for a product that computes its gradient to update it in its store.
    ///
    /// # Panics
    /// If `range` reaches past the optimised vector or straddles a decayed range's edge.
    pub(crate) fn fused(&mut self, range: Range<usize>) -> FusedAdam<'_, T> {
        assert!(range.end <= self.m.len(), "Adam over {} values: range {range:?}", self.m.len());
        let overlap = |r: &Range<usize>| r.start < range.end && range.start < r.end;
        let d = match self.decay.iter().find(|(r, _)| overlap(r)) {
            Some((r, d)) => {
                assert!(
                    r.start <= range.start && range.end <= r.end,
                    "Adam: range {range:?} straddles the decayed range {r:?}"
                );
                Some(*d)
            }
            None => None,
        };
        let step = self.constants(d);
        FusedAdam { m: &mut self.m[range.clone()], v: &mut self.v[range], step }
    }
}

/// [`adam_update`], its halves on two threads when [`super::with_gemm_threads`]
/// allows two and the range is long (element-wise, so the result is the same).
fn adam_update_split(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], s: AdamStep) {
    const PARALLEL_MIN: usize = 1 << 16;
    if p.len() < PARALLEL_MIN || super::gemm::gemm_threads() < 2 {
        return adam_update(p, g, m, v, s);
    }
    let half = p.len() / 2;
    let (p0, p1) = p.split_at_mut(half);
    let (g0, g1) = g.split_at(half);
    let (m0, m1) = m.split_at_mut(half);
    let (v0, v1) = v.split_at_mut(half);
    crate::par::join(|| adam_update(p0, g0, m0, v0, s), || adam_update(p1, g1, m1, v1, s));
}

/// `θ ← θ − lr · g`.
pub fn sgd_step<T: Scalar>(p: &mut [T], g: &[T], lr: T) {
    for (p, &g) in p.iter_mut().zip(g) {
        *p -= lr * g;
    }
}

/// Polyak averaging of a target network: `θ̄ ← (1 − τ) θ̄ + τ θ`.
pub fn polyak<T: Scalar>(target: &mut [T], online: &[T], tau: T) {
    for (t, &o) in target.iter_mut().zip(online) {
        *t = (T::one() - tau) * *t + tau * o;
    }
}

/// Constants of one Adam step (see [`Adam`]), in the scalar type of the parameters.
#[derive(Debug, Clone, Copy)]
pub struct AdamStep<T = f32> {
    /// β₁, β₂.
    pub beta: (T, T),
    /// `1 − β₁`, `1 − β₂`, rounded from f64 (as PyTorch: `1 − f32(0.999)` is 1.3e-5 off).
    pub one_minus_beta: (T, T),
    /// `lr / (1 − β₁ᵗ)`.
    pub step_size: T,
    /// `1 / √(1 − β₂ᵗ)`.
    pub inv_bias2_sqrt: T,
    /// ε.
    pub eps: T,
    /// L2 coefficient added to the gradient.
    pub l2: T,
    /// Decoupled decay factor `lr · λ`.
    pub decoupled: T,
}

impl<T: Scalar> AdamStep<T> {
    /// The same constants in another scalar type (an identity between f32 and f32).
    pub fn cast<U: Scalar>(self) -> AdamStep<U> {
        let c = |x: T| U::of(x.f64());
        AdamStep {
            beta: (c(self.beta.0), c(self.beta.1)),
            one_minus_beta: (c(self.one_minus_beta.0), c(self.one_minus_beta.1)),
            step_size: c(self.step_size),
            inv_bias2_sqrt: c(self.inv_bias2_sqrt),
            eps: c(self.eps),
            l2: c(self.l2),
            decoupled: c(self.decoupled),
        }
    }

    /// One parameter's update along its gradient `g` (PyTorch's formula; `√v` is multiplied
    /// by `1/√(1 − β₂ᵗ)` where PyTorch divides, and moments below 1e-30 are flushed to zero).
    /// Every Adam path computes exactly this — the slice kernel, the portable GEMM store and
    /// (in vector form, `fast_f32::avx512::adam_lanes`) the AVX-512 one — so a fused step gives the
    /// parameters a separate one would.
    #[inline(always)]
    pub fn apply(&self, p: &mut T, g: T, m: &mut T, v: &mut T) {
        let ((b1, b2), (c1, c2)) = (self.beta, self.one_minus_beta);
        let gi = g + self.l2 * *p;
        *m = flush_tiny(b1 * *m + c1 * gi);
        *v = flush_tiny(b2 * *v + c2 * gi * gi);
        let denom = v.sqrt() * self.inv_bias2_sqrt + self.eps;
        *p = *p * (T::one() - self.decoupled) - self.step_size * *m / denom;
    }
}

/// Zero for |x| < 1e-30: a parameter whose gradient stays zero (a dead ReLU unit) would decay
/// its moments by β each step into subnormal numbers, and arithmetic on subnormals takes a
/// microcode assist (~100× slower; measured: Adam went from 7 % to 15 % of a training step).
/// The flushed values would change a step by less than 1e-22 relative.
#[inline(always)]
fn flush_tiny<T: Scalar>(x: T) -> T {
    if x.abs() < T::of(1e-30) { T::zero() } else { x }
}

kernel!(
    /// One Adam update of a range ([`AdamStep::apply`] on every element).
    adam_update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], s: AdamStep) {
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            s.apply(p, g, m, v);
        }
    }
);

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

    #[test]
    fn the_adam_kernel_is_the_exact_step_to_f32_precision() {
        // Parameters, gradients and moments over many scales, exact zeros among them, and
        // both kinds of decay.
        let n = 4099;
        let x = |i: usize, salt: usize| {
            let u = ((i * 2_654_435_761 + salt * 40_503) % 10_007) as f32 / 10_007.0 - 0.5;
            if i % 97 == salt { 0.0 } else { u * 10f32.powi((i % 11) as i32 - 6) }
        };
        for (l2, decoupled) in [(0.0, 0.0), (1e-4, 0.0), (0.0, 3e-6)] {
            let s = AdamStep {
                beta: (0.9, 0.999),
                one_minus_beta: (0.1, (1.0f64 - 0.999) as f32),
                step_size: 1e-3 / (1.0 - 0.9f32.powi(3)),
                inv_bias2_sqrt: (1.0 / (1.0 - 0.999f64.powi(3)).sqrt()) as f32,
                eps: 1e-8,
                l2,
                decoupled,
            };
            let g: Vec<f32> = (0..n).map(|i| x(i, 1)).collect();
            let mut p: Vec<f32> = (0..n).map(|i| x(i, 2) * 100.0).collect();
            let mut m: Vec<f32> = (0..n).map(|i| x(i, 3)).collect();
            let mut v: Vec<f32> = (0..n).map(|i| x(i, 4).abs()).collect();
            let (p0, m0, v0) = (p.clone(), m.clone(), v.clone());
            adam_update(&mut p, &g, &mut m, &mut v, s);
            let s64: AdamStep<f64> = s.cast();
            for i in 0..n {
                // The moments take the scalar f32 arithmetic exactly.
                let (mut pe, mut me, mut ve) = (p0[i], m0[i], v0[i]);
                s.apply(&mut pe, g[i], &mut me, &mut ve);
                assert_eq!((m[i], v[i]), (me, ve), "moments at {i}");
                // The parameter: the scalar f32 arithmetic exactly, and the f64 step to within
                // two f32 roundings of p and 1e-6 of the step.
                assert_eq!(p[i], pe, "parameter at {i}");
                let (mut p64, mut m64, mut v64) = (p0[i] as f64, m0[i] as f64, v0[i] as f64);
                s64.apply(&mut p64, g[i] as f64, &mut m64, &mut v64);
                let step = (p64 - p0[i] as f64).abs();
                let tol = 2.0 * f32::EPSILON as f64 * p64.abs() + 1e-6 * step + 1e-45;
                assert!(
                    (p[i] as f64 - p64).abs() <= tol,
                    "p at {i}: {} against {p64} (step {step:e})",
                    p[i]
                );
            }
        }
    }
}
