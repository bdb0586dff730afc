//! Vectorised f32 element-wise kernels: the activations and their derivatives, column sums and
//! the ensemble's Gaussian NLL, and the `kernel!` macro that builds them; the GRU's gates,
//! the Gaussian head's bounds and the Adam update are built with it beside their layers.
//!
//! The library is built for baseline x86-64 (SSE2), so loops the compiler vectorises are 4
//! wide at best, and `f32::exp` is a scalar libm call (~7 ns). Here each kernel is written once
//! as plain branch-free arithmetic (`exp` by Cody–Waite range reduction and Cephes' degree-6
//! polynomial, relative error < 2e-7), compiled three times — for AVX-512F, for AVX2 + FMA
//! and for the baseline — and picked at run time. The f64 path (gradient checks) keeps the
//! exact `std` functions.

/// `eˣ` for f32, branch-free: `x = k ln 2 + r`, `eʳ` by polynomial, `2ᵏ` by exponent bits.
/// Inputs are clamped to [−87.3, 88.3], so `2ᵏ` stays a normal f32 (e^88.3 ≈ 2.1e38).
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const C1: f32 = 0.693_359_4;
    const C2: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.3, 88.3);
    // Round x·log2(e) to the nearest integer with the 1.5·2²³ trick: the sum's low mantissa
    // bits are the integer, so both k as f32 and as i32 come without conversion instructions.
    const MAGIC: f32 = 12_582_912.0;
    let shifted = x * LOG2E + MAGIC;
    let k = shifted - MAGIC;
    let k_int = shifted.to_bits() as i32 - MAGIC.to_bits() as i32;
    let r = x - k * C1 - k * C2;
    let mut p = 1.987_569_1e-4;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e_r = p * r * r + r + 1.0;
    let scale = f32::from_bits(((k_int + 127) as u32) << 23);
    e_r * scale
}

/// `ln x` for positive normal f32, branch-free (Cephes `logf`): `x = 2ᵉ · m` with
/// `m ∈ [√½, √2)`, `ln m` by a degree-9 polynomial in `m − 1`.
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits() as i32;
    let mut e = ((bits >> 23) & 0xFF) - 126;
    // m ∈ [0.5, 1)
    let mut m = f32::from_bits(((bits & 0x007F_FFFF) | 0x3F00_0000) as u32);
    let small = m < std::f32::consts::FRAC_1_SQRT_2;
    e -= small as i32;
    m = if small { m + m - 1.0 } else { m - 1.0 };
    let z = m * m;
    let mut y = 7.037_683_6e-2;
    y = y * m - 1.151_461e-1;
    y = y * m + 1.167_699_9e-1;
    y = y * m - 1.242_014_1e-1;
    y = y * m + 1.424_932_3e-1;
    y = y * m - 1.666_805_7e-1;
    y = y * m + 2.000_071_4e-1;
    y = y * m - 2.499_999_4e-1;
    y = y * m + 3.333_333e-1;
    y *= m * z;
    let ef = e as f32;
    y += -2.121_944_4e-4 * ef;
    y += -0.5 * z;
    m + y + 0.693_359_4 * ef
}

/// `ln(1 + u)` for `u > −1`, accurate for small `u`: `ln(w) · u / (w − 1)` with `w = 1 + u`
/// (the rounding of `w` cancels).
#[inline(always)]
pub fn ln_1p(u: f32) -> f32 {
    let w = 1.0 + u;
    let d = w - 1.0;
    if d == 0.0 { u } else { ln(w) * (u / d) }
}

/// `σ(z) = 1 / (1 + e^{−z})`.
#[inline(always)]
pub fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + exp(-z))
}

/// `tanh z = 1 − 2 / (e^{2z} + 1)`.
#[inline(always)]
pub fn tanh(z: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * z) + 1.0)
}

/// Declares a slice kernel with a baseline, an AVX2 + FMA and an AVX-512F build, dispatched at
/// run time. The body is plain arithmetic, which the compiler never fuses into FMAs, so every
/// build gives the same bits.
macro_rules! kernel {
    ($(#[$doc:meta])* $name:ident($($arg:ident: $ty:ty),*) $body:block) => {
        kernel!($(#[$doc])* $name($($arg: $ty),*) -> () $body);
    };
    ($(#[$doc:meta])* $name:ident($($arg:ident: $ty:ty),*) -> $ret:ty $body:block) => {
        $(#[$doc])*
        pub fn $name($($arg: $ty),*) -> $ret {
            #[inline(always)]
            fn body($($arg: $ty),*) -> $ret $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn wide($($arg: $ty),*) -> $ret {
                    body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F (just checked).
                    return unsafe { wide($($arg),*) };
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the CPU supports AVX2 and FMA (just checked).
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}
pub(crate) use kernel;

kernel!(
    /// `y = max(z, 0)`.
    relu_forward(z: &[f32], y: &mut [f32]) {
        for (y, &z) in y.iter_mut().zip(z) {
            *y = if z > 0.0 { z } else { 0.0 };
        }
    }
);

kernel!(
    /// `d ← d · [y > 0]` (ReLU, from its output: `y > 0` exactly when `z > 0`).
    relu_backward(y: &[f32], d: &mut [f32]) {
        for (d, &y) in d.iter_mut().zip(y) {
            *d = if y > 0.0 { *d } else { 0.0 };
        }
    }
);

/// `y = z σ(z)`.
pub fn silu_forward(z: &[f32], y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F (just checked).
        return unsafe { avx512::silu_forward(z, y) };
    }
    #[cfg(target_arch = "x86_64")]
    if super::gemm::avx2::available() {
        // SAFETY: the CPU supports AVX2 and FMA (just checked).
        return unsafe { super::gemm::avx2::silu_forward(z, y) };
    }
    for (y, &z) in y.iter_mut().zip(z) {
        *y = z * sigmoid(z);
    }
}

kernel!(
    /// `d ← d · s`, with `s = f'(z)` kept by the forward pass (SiLU).
    times_cached_slope(s: &[f32], d: &mut [f32]) {
        for (d, &s) in d.iter_mut().zip(s) {
            *d *= s;
        }
    }
);

/// Activations with AVX-512 intrinsics: `2ᵏ` by `vscalefps`, reciprocals by `vrcp14ps` and one
/// Newton step (28 bits), masked loads and stores for the tail. The 16-lane [`avx512::activate`]
/// and [`avx512::times_slope`] are also what the GEMM kernel applies to a finished tile.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
    use std::arch::x86_64::*;

    use crate::nn::Activation;

    /// `1/x` to f32 precision: 14-bit estimate, one Newton step.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn reciprocal(x: __m512) -> __m512 {
        let r = _mm512_rcp14_ps(x);
        _mm512_mul_ps(r, _mm512_fnmadd_ps(x, r, _mm512_set1_ps(2.0)))
    }

    /// `AdamStep::apply` on 16 lanes (the fused GEMM store's Adam): `(p, m, v)` after
    /// one step along `g`, the same operations in the same order, so the result is the scalar
    /// one bit for bit. The square root and the division stay on the divider: with one
    /// division fewer than PyTorch's formula, Adam is no longer divider-bound (measured over
    /// the ensemble's 928 k parameters: 0.58–0.60 ms with PyTorch's two divisions, 0.45–0.49
    /// with one, 0.51 with both replaced by refined estimates).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) fn adam_lanes(
        s: &crate::nn::optim::AdamStep<f32>,
        g: __m512,
        p: __m512,
        m: __m512,
        v: __m512,
    ) -> (__m512, __m512, __m512) {
        let k = _mm512_set1_ps;
        // Zero where |x| < 1e-30, as `flush_tiny` (NaN kept: the comparison is unordered).
        let flush = |x: __m512| {
            _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_NLT_UQ>(_mm512_abs_ps(x), k(1e-30)), x)
        };
        let ((b1, b2), (c1, c2)) = (s.beta, s.one_minus_beta);
        let gi = _mm512_add_ps(g, _mm512_mul_ps(k(s.l2), p));
        let m = flush(_mm512_add_ps(_mm512_mul_ps(k(b1), m), _mm512_mul_ps(k(c1), gi)));
        let g2 = _mm512_mul_ps(_mm512_mul_ps(k(c2), gi), gi);
        let v = flush(_mm512_add_ps(_mm512_mul_ps(k(b2), v), g2));
        let denom = _mm512_add_ps(_mm512_mul_ps(_mm512_sqrt_ps(v), k(s.inv_bias2_sqrt)), k(s.eps));
        let shrunk = _mm512_mul_ps(p, k(1.0 - s.decoupled));
        let p = _mm512_sub_ps(shrunk, _mm512_div_ps(_mm512_mul_ps(k(s.step_size), m), denom));
        (p, m, v)
    }

    /// `eˣ` as [`super::exp`], 16 lanes.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn exp(x: __m512) -> __m512 {
        let x = _mm512_min_ps(_mm512_max_ps(x, _mm512_set1_ps(-87.3)), _mm512_set1_ps(88.3));
        let scaled = _mm512_mul_ps(x, _mm512_set1_ps(std::f32::consts::LOG2_E));
        let k = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(scaled);
        let r = _mm512_fnmadd_ps(k, _mm512_set1_ps(0.693_359_4), x);
        let r = _mm512_fnmadd_ps(k, _mm512_set1_ps(-2.121_944_4e-4), r);
        let mut p = _mm512_set1_ps(1.987_569_1e-4);
        for c in [1.398_199_9e-3, 8.333_452e-3, 4.166_579_6e-2, 1.666_666_5e-1, 0.5] {
            p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(c));
        }
        let e_r = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), _mm512_add_ps(r, _mm512_set1_ps(1.0)));
        _mm512_scalef_ps(e_r, k)
    }

    /// `f(z)` of 16 lanes, as [`Activation::value`] (reciprocals to f32 precision).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) fn activate(f: Activation, z: __m512) -> __m512 {
        let one = _mm512_set1_ps(1.0);
        match f {
            Activation::Identity => z,
            Activation::Relu => _mm512_max_ps(z, _mm512_setzero_ps()),
            Activation::Silu => _mm512_mul_ps(
                z,
                reciprocal(_mm512_add_ps(one, exp(_mm512_sub_ps(_mm512_setzero_ps(), z)))),
            ),
            Activation::Tanh => {
                let e = exp(_mm512_add_ps(z, z));
                _mm512_fnmadd_ps(_mm512_set1_ps(2.0), reciprocal(_mm512_add_ps(e, one)), one)
            }
            Activation::Sigmoid => {
                reciprocal(_mm512_add_ps(one, exp(_mm512_sub_ps(_mm512_setzero_ps(), z))))
            }
        }
    }

    /// `(f(z), f'(z))` of 16 lanes, as [`Activation::value_and_slope`]: what the forward pass
    /// keeps for an activation that needs its slope (SiLU: `σ + y(1 − σ)`).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) fn activate_with_slope(f: Activation, z: __m512) -> (__m512, __m512) {
        let one = _mm512_set1_ps(1.0);
        match f {
            Activation::Silu => {
                let s = reciprocal(_mm512_add_ps(one, exp(_mm512_sub_ps(_mm512_setzero_ps(), z))));
                let y = _mm512_mul_ps(z, s);
                (y, _mm512_fmadd_ps(y, _mm512_sub_ps(one, s), s))
            }
            f => {
                let y = activate(f, z);
                (y, times_slope(f, one, y, one))
            }
        }
    }

    /// `d · f'(z)` of 16 lanes given `y = f(z)` and the kept slope `s` (read by SiLU only), as
    /// [`Activation::times_slope`].
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) fn times_slope(f: Activation, d: __m512, y: __m512, s: __m512) -> __m512 {
        let one = _mm512_set1_ps(1.0);
        match f {
            Activation::Identity => d,
            Activation::Relu => {
                _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(y, _mm512_setzero_ps()), d)
            }
            Activation::Silu => _mm512_mul_ps(d, s),
            Activation::Tanh => _mm512_mul_ps(d, _mm512_fnmadd_ps(y, y, one)),
            Activation::Sigmoid => _mm512_mul_ps(d, _mm512_mul_ps(y, _mm512_sub_ps(one, y))),
        }
    }

    fn tail_mask(n: usize, start: usize) -> __mmask16 {
        if n - start >= 16 { 0xFFFF } else { (1u16 << (n - start)) - 1 }
    }

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn silu_forward(z: &[f32], y: &mut [f32]) {
        let n = z.len().min(y.len());
        for start in (0..n).step_by(16) {
            let mask = tail_mask(n, start);
            // SAFETY: the mask limits every access to indices below n.
            unsafe {
                let zv = _mm512_maskz_loadu_ps(mask, z.as_ptr().add(start));
                let out = activate(Activation::Silu, zv);
                _mm512_mask_storeu_ps(y.as_mut_ptr().add(start), mask, out);
            }
        }
    }
}

kernel!(
    /// `y = tanh z`.
    tanh_forward(z: &[f32], y: &mut [f32]) {
        for (y, &z) in y.iter_mut().zip(z) {
            *y = tanh(z);
        }
    }
);

kernel!(
    /// `y = σ(z)`.
    sigmoid_forward(z: &[f32], y: &mut [f32]) {
        for (y, &z) in y.iter_mut().zip(z) {
            *y = sigmoid(z);
        }
    }
);

kernel!(
    /// `d ← d (1 − y²)` (tanh, from its output).
    tanh_backward(y: &[f32], d: &mut [f32]) {
        for (d, &y) in d.iter_mut().zip(y) {
            *d *= 1.0 - y * y;
        }
    }
);

kernel!(
    /// `d ← d y (1 − y)` (sigmoid, from its output).
    sigmoid_backward(y: &[f32], d: &mut [f32]) {
        for (d, &y) in d.iter_mut().zip(y) {
            *d *= y * (1.0 - y);
        }
    }
);

/// `softplus(x) = ln(1 + eˣ)`, branch-free.
#[inline(always)]
pub fn softplus(x: f32) -> f32 {
    // max(x, 0) + ln(1 + e^{−|x|}): no overflow for large x, exact limit for small.
    x.max(0.0) + ln_1p(exp(-x.abs()))
}

/// `(σ(x), softplus(x))` from one exponential: with `e = e^{−|x|}`,
/// `softplus(x) = max(x, 0) + ln(1 + e)` and `σ(x) = 1/(1 + e)` for `x ≥ 0`, `e/(1 + e)` below.
#[inline(always)]
pub fn sigmoid_softplus(x: f32) -> (f32, f32) {
    let e = exp(-x.abs());
    let inv = 1.0 / (1.0 + e);
    let s = if x >= 0.0 { inv } else { e * inv };
    (s, x.max(0.0) + ln_1p(e))
}

kernel!(
    /// `g += Σ_columns m` for a column-major `m` with `g.len()` rows (a bias gradient).
    add_column_sums(m: &[f32], g: &mut [f32]) {
        for col in m.chunks_exact(g.len()) {
            for (g, &x) in g.iter_mut().zip(col) {
                *g += x;
            }
        }
    }
);

kernel!(
    /// [`super::gaussian_nll`] for f32: gradients in one vectorised pass; the loss summed in 16
    /// interleaved partial sums (so it vectorises too).
    gaussian_nll(mean: &[f32], logvar: &[f32], target: &[f32], grad_mean: &mut [f32], grad_logvar: &mut [f32]) -> f32 {
        let inv_n = 1.0 / mean.len() as f32;
        let mut partial = [0.0f32; 16];
        // Element k adds into partial[k % 16]; whole blocks of 16 make that the lane index, so
        // the loop vectorises (an index taken modulo 16 per element kept it scalar).
        let mut lane = |k: usize, (m, lv, t): (f32, f32, f32), gm: &mut f32, gl: &mut f32| {
            let e = m - t;
            let inv_var = exp(-lv);
            partial[k] += e * e * inv_var + lv;
            *gm = 2.0 * e * inv_var * inv_n;
            *gl = (1.0 - e * e * inv_var) * inv_n;
        };
        let blocks = mean.chunks_exact(16).zip(logvar.chunks_exact(16)).zip(target.chunks_exact(16));
        let out = grad_mean.chunks_exact_mut(16).zip(grad_logvar.chunks_exact_mut(16));
        for (((m, lv), t), (gm, gl)) in blocks.zip(out) {
            for k in 0..16 {
                lane(k, (m[k], lv[k], t[k]), &mut gm[k], &mut gl[k]);
            }
        }
        let done = mean.len() / 16 * 16;
        for k in done..mean.len() {
            lane(k - done, (mean[k], logvar[k], target[k]), &mut grad_mean[k], &mut grad_logvar[k]);
        }
        partial.iter().sum::<f32>() * inv_n
    }
);

#[cfg(test)]
mod tests {
    use super::*;

    fn max_rel_error(f: impl Fn(f32) -> f32, exact: impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
        (0..200_001)
            .map(|i| {
                let x = (lo + (hi - lo) * i as f64 / 200_000.0) as f32;
                let e = exact(x as f64);
                ((f(x) as f64 - e) / e.abs().max(1e-30)).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn exp_sigmoid_tanh_are_accurate_to_f32_precision() {
        let exp_err = max_rel_error(exp, f64::exp, -87.0, 88.3);
        assert!(exp_err < 3e-7, "exp relative error {exp_err:e}");
        let sig_err = max_rel_error(sigmoid, |z| 1.0 / (1.0 + (-z).exp()), -80.0, 80.0);
        assert!(sig_err < 4e-7, "sigmoid relative error {sig_err:e}");
        // tanh near 0 loses relative precision through 1 − 2/(e^{2z}+1); absolute error instead.
        let tanh_abs = (0..200_001)
            .map(|i| {
                let z = -20.0 + 40.0 * i as f64 / 200_000.0;
                (tanh(z as f32) as f64 - (z as f32 as f64).tanh()).abs()
            })
            .fold(0.0, f64::max);
        assert!(tanh_abs < 3e-7, "tanh absolute error {tanh_abs:e}");
        let ln_err = max_rel_error(ln, f64::ln, 1e-30, 1e30);
        assert!(ln_err < 3e-7, "ln relative error {ln_err:e}");
        let ln_err_unit = max_rel_error(ln, f64::ln, 0.5, 2.0);
        assert!(ln_err_unit < 3e-6, "ln relative error near 1: {ln_err_unit:e}");
        let l1p = max_rel_error(ln_1p, f64::ln_1p, -0.9, 30.0);
        assert!(l1p < 3e-7, "ln_1p relative error {l1p:e}");
        let l1p_small = max_rel_error(ln_1p, f64::ln_1p, 1e-9, 1e-3);
        assert!(l1p_small < 3e-7, "ln_1p relative error for small u {l1p_small:e}");
        assert_eq!(exp(-200.0), exp(-87.3));
        assert!(exp(200.0).is_finite() && sigmoid(-200.0) >= 0.0 && sigmoid(200.0) == 1.0);
    }

    #[test]
    fn slice_kernels_match_their_scalar_definitions() {
        let z: Vec<f32> = (0..1000).map(|i| (i as f32 - 500.0) / 50.0).collect();
        let mut y = vec![0.0; z.len()];
        silu_forward(&z, &mut y);
        for (y, &z) in y.iter().zip(&z) {
            assert!((*y as f64 - z as f64 / (1.0 + (-z as f64).exp())).abs() < 1e-5);
        }
        // The slope SiLU's forward pass keeps (σ + y(1 − σ)) against the derivative in f64.
        for &z in &z {
            let s = 1.0 / (1.0 + (-z as f64).exp());
            let slope = crate::nn::Activation::Silu.value_and_slope(z).1 as f64;
            assert!((slope - s * (1.0 + z as f64 * (1.0 - s))).abs() < 1e-6, "silu' at {z}");
        }
        let mut relu = vec![0.0; z.len()];
        relu_forward(&z, &mut relu);
        let mut d = vec![1.0; z.len()];
        relu_backward(&relu, &mut d);
        assert!(d.iter().zip(&z).all(|(d, z)| *d == if *z > 0.0 { 1.0 } else { 0.0 }));
    }
}
