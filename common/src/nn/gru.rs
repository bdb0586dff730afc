//! Gated recurrent unit over a sequence, with backpropagation through time.
//!
//! PyTorch's convention (Cho et al. 2014), per step with input `x_t` and state `h_{t−1}`:
//! `r = σ(W_ir x + b_ir + W_hr h + b_hr)`,
//! `z = σ(W_iz x + b_iz + W_hz h + b_hz)`,
//! `n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))`,
//! `h_t = (1 − z) ⊙ n + z ⊙ h_{t−1}`, with `h_{−1} = 0`.
//! `W_i` is `3H × I` and `W_h` is `3H × H`, gates stacked as `[r; z; n]`.
//! A batch of `n` sequences of length `T` has inputs `x` laid out step-major: step `t` is the
//! `I × n` block `x[t·I·n..]`.

use rand::{Rng, RngExt};

use super::Scalar;
use super::activation::sigmoid;
use super::linear::add_column_sums;
use super::mlp::fit;
use super::params::{ParamKind, ParamLayout};
use super::scalar::{Mat, MatMut, as_f32, as_f32_mut, gemm, gemm_bias};

/// A GRU's shape and where its tensors sit in a flat parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gru {
    /// Input width `I`.
    pub in_dim: usize,
    /// Hidden width `H`.
    pub hidden: usize,
    w_i: usize,
    w_h: usize,
    b_i: usize,
    b_h: usize,
}

/// Forward values of one batch of sequences.
#[derive(Debug, Clone, Default)]
pub struct GruCache<T> {
    n: usize,
    /// `H × n`: the length of one state block.
    state_len: usize,
    steps: usize,
    x: Vec<T>,
    /// `h_{−1}` (the initial state), then `h_t` for t = 0..T (`H × n` per step).
    h: Vec<T>,
    /// `r, z, n` per step (`3H × n`).
    gates: Vec<T>,
    /// `W_hn h + b_hn` per step (`H × n`).
    hn: Vec<T>,
    gi: Vec<T>,
    gh: Vec<T>,
    d_gi: Vec<T>,
    d_gh: Vec<T>,
    dh: Vec<T>,
}

impl<T: Scalar> GruCache<T> {
    /// All hidden states h_0 … h_{T−1}, step-major (`T` blocks of `H × n`).
    pub fn hidden_states(&self) -> &[T] {
        &self.h[self.state_len..]
    }

    /// `∂L/∂h_{−1}` (`H × n`) after [`Gru::backward`].
    pub fn initial_state_grad(&self) -> &[T] {
        &self.dh
    }
}

impl Gru {
    /// Adds `{name}.weight_ih` (`3H × I`), `.weight_hh` (`3H × H`), `.bias_ih`, `.bias_hh`.
    pub fn new(
        layout: &mut ParamLayout,
        name: &str,
        layer: usize,
        in_dim: usize,
        hidden: usize,
    ) -> Self {
        let h3 = 3 * hidden;
        let w_i =
            layout.push(format!("{name}.weight_ih"), ParamKind::Weight, &[h3, in_dim], Some(layer));
        let w_h =
            layout.push(format!("{name}.weight_hh"), ParamKind::Weight, &[h3, hidden], Some(layer));
        let b_i = layout.push(format!("{name}.bias_ih"), ParamKind::Bias, &[h3], Some(layer));
        let b_h = layout.push(format!("{name}.bias_hh"), ParamKind::Bias, &[h3], Some(layer));
        Self { in_dim, hidden, w_i, w_h, b_i, b_h }
    }

    /// PyTorch's initialisation: every tensor `U(±1/√H)`.
    pub fn init<T: Scalar>(&self, p: &mut [T], rng: &mut dyn Rng) {
        let bound = 1.0 / (self.hidden as f64).sqrt();
        let end = self.b_h + 3 * self.hidden;
        for v in &mut p[self.w_i..end] {
            *v = T::of(rng.random_range(-bound..bound));
        }
    }

    fn w_i<'a, T: Scalar>(&self, p: &'a [T]) -> Mat<'a, T> {
        Mat::col_major(&p[self.w_i..], 3 * self.hidden, self.in_dim)
    }

    fn w_h<'a, T: Scalar>(&self, p: &'a [T]) -> Mat<'a, T> {
        Mat::col_major(&p[self.w_h..], 3 * self.hidden, self.hidden)
    }

    /// Runs `n` sequences of `steps` inputs (`x` step-major, `I × n` per step) from the zero
    /// state; the hidden states are `cache.hidden_states()`.
    pub fn forward<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        n: usize,
        steps: usize,
        cache: &mut GruCache<T>,
    ) {
        self.forward_from(p, x, None, n, steps, cache)
    }

    /// As [`Gru::forward`], from the state `h0` (`H × n`) when given: one step (`steps = 1`)
    /// is the GRU cell `h' = GRU(x, h)`.
    pub fn forward_from<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        h0: Option<&[T]>,
        n: usize,
        steps: usize,
        cache: &mut GruCache<T>,
    ) {
        let (hd, h3) = (self.hidden, 3 * self.hidden);
        cache.n = n;
        cache.steps = steps;
        cache.state_len = hd * n;
        fit(&mut cache.x, self.in_dim * n * steps);
        cache.x.copy_from_slice(&x[..self.in_dim * n * steps]);
        // Block 0 of `h` is the initial state h_{−1}; block t + 1 is h_t.
        fit(&mut cache.h, hd * n * (steps + 1));
        match h0 {
            Some(h0) => cache.h[..hd * n].copy_from_slice(&h0[..hd * n]),
            None => cache.h[..hd * n].fill(T::zero()),
        }
        fit(&mut cache.gates, h3 * n * steps);
        fit(&mut cache.hn, hd * n * steps);
        fit(&mut cache.gi, h3 * n);
        fit(&mut cache.gh, h3 * n);
        for t in 0..steps {
            let xt = Mat::col_major(&cache.x[t * self.in_dim * n..], self.in_dim, n);
            let (before, now) = cache.h.split_at_mut((t + 1) * hd * n);
            let h_prev = &before[t * hd * n..];
            // gi = W_i x + b_i, gh = W_h h + b_h.
            gemm_bias(
                self.w_i(p),
                xt,
                &p[self.b_i..self.b_i + h3],
                &mut MatMut::col_major(&mut cache.gi, h3, n),
            );
            gemm_bias(
                self.w_h(p),
                Mat::col_major(h_prev, hd, n),
                &p[self.b_h..self.b_h + h3],
                &mut MatMut::col_major(&mut cache.gh, h3, n),
            );
            let gates = &mut cache.gates[t * h3 * n..(t + 1) * h3 * n];
            let hn = &mut cache.hn[t * hd * n..(t + 1) * hd * n];
            let now = &mut now[..hd * n];
            if let (Some(gi), Some(gh), Some(hp), Some(gates), Some(hn), Some(now)) = (
                as_f32(&cache.gi),
                as_f32(&cache.gh),
                as_f32(&h_prev[..hd * n]),
                as_f32_mut(gates),
                as_f32_mut(hn),
                as_f32_mut(now),
            ) {
                kernels::gru_gates(hd, gi, gh, hp, gates, hn, now);
                continue;
            }
            for s in 0..n {
                let (gi, gh) = (&cache.gi[s * h3..(s + 1) * h3], &cache.gh[s * h3..(s + 1) * h3]);
                for j in 0..hd {
                    let r = sigmoid(gi[j] + gh[j]);
                    let z = sigmoid(gi[hd + j] + gh[hd + j]);
                    let cand = (gi[2 * hd + j] + r * gh[2 * hd + j]).fast_tanh();
                    gates[s * h3 + j] = r;
                    gates[s * h3 + hd + j] = z;
                    gates[s * h3 + 2 * hd + j] = cand;
                    hn[s * hd + j] = gh[2 * hd + j];
                    now[s * hd + j] = (T::one() - z) * cand + z * h_prev[s * hd + j];
                }
            }
        }
    }

    /// Backpropagation through time: `dh_out` is `∂L/∂h_t` for every step (step-major, like
    /// the hidden states); writes `∂L/∂θ` into `g` and `∂L/∂x` if asked, and leaves
    /// `∂L/∂h_{−1}` in `cache.initial_state_grad()`.
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        cache: &mut GruCache<T>,
        dh_out: &[T],
        g: &mut [T],
        mut dx: Option<&mut [T]>,
    ) {
        let (hd, h3, n, steps) = (self.hidden, 3 * self.hidden, cache.n, cache.steps);
        cache.d_gi.resize(h3 * n, T::zero());
        cache.d_gh.resize(h3 * n, T::zero());
        cache.dh.clear();
        cache.dh.resize(hd * n, T::zero()); // ∂L/∂h_t flowing back from step t + 1
        // The steps add their contributions; the tensors are contiguous from `w_i` to `b_h`.
        g[self.w_i..self.b_h + h3].fill(T::zero());
        for t in (0..steps).rev() {
            let gates = &cache.gates[t * h3 * n..(t + 1) * h3 * n];
            let hn = &cache.hn[t * hd * n..(t + 1) * hd * n];
            let h_prev = &cache.h[t * hd * n..(t + 1) * hd * n];
            let dh_t = &dh_out[t * hd * n..(t + 1) * hd * n];
            if let (
                Some(gates),
                Some(hn),
                Some(hp),
                Some(dho),
                Some(carry),
                Some(d_gi),
                Some(d_gh),
            ) = (
                as_f32(gates),
                as_f32(hn),
                as_f32(h_prev),
                as_f32(dh_t),
                as_f32_mut(&mut cache.dh),
                as_f32_mut(&mut cache.d_gi),
                as_f32_mut(&mut cache.d_gh),
            ) {
                kernels::gru_gates_backward(hd, gates, hn, hp, dho, carry, d_gi, d_gh);
            } else {
                for s in 0..n {
                    for j in 0..hd {
                        let dh = cache.dh[s * hd + j] + dh_out[t * hd * n + s * hd + j];
                        let (r, z, cand) =
                            (gates[s * h3 + j], gates[s * h3 + hd + j], gates[s * h3 + 2 * hd + j]);
                        let d_cand = dh * (T::one() - z);
                        let d_z = dh * (h_prev[s * hd + j] - cand);
                        let d_an = d_cand * (T::one() - cand * cand);
                        let d_r = d_an * hn[s * hd + j];
                        let d_ar = d_r * r * (T::one() - r);
                        let d_az = d_z * z * (T::one() - z);
                        cache.d_gi[s * h3 + j] = d_ar;
                        cache.d_gi[s * h3 + hd + j] = d_az;
                        cache.d_gi[s * h3 + 2 * hd + j] = d_an;
                        cache.d_gh[s * h3 + j] = d_ar;
                        cache.d_gh[s * h3 + hd + j] = d_az;
                        cache.d_gh[s * h3 + 2 * hd + j] = d_an * r;
                        // The direct path h_{t−1} → h_t; the W_h path is added below.
                        cache.dh[s * hd + j] = dh * z;
                    }
                }
            }
            let d_gi = Mat::col_major(&cache.d_gi, h3, n);
            let d_gh = Mat::col_major(&cache.d_gh, h3, n);
            let xt = Mat::col_major(&cache.x[t * self.in_dim * n..], self.in_dim, n);
            gemm(
                T::one(),
                d_gi,
                xt.t(),
                T::one(),
                &mut MatMut::col_major(&mut g[self.w_i..], h3, self.in_dim),
            );
            add_column_sums(&cache.d_gi, &mut g[self.b_i..self.b_i + h3]);
            add_column_sums(&cache.d_gh, &mut g[self.b_h..self.b_h + h3]);
            if let Some(dx) = dx.as_deref_mut() {
                let out = &mut dx[t * self.in_dim * n..(t + 1) * self.in_dim * n];
                gemm(
                    T::one(),
                    self.w_i(p).t(),
                    d_gi,
                    T::zero(),
                    &mut MatMut::col_major(out, self.in_dim, n),
                );
            }
            let h_prev = Mat::col_major(h_prev, hd, n);
            gemm(
                T::one(),
                d_gh,
                h_prev.t(),
                T::one(),
                &mut MatMut::col_major(&mut g[self.w_h..], h3, hd),
            );
            gemm(
                T::one(),
                self.w_h(p).t(),
                d_gh,
                T::one(),
                &mut MatMut::col_major(&mut cache.dh, hd, n),
            );
        }
    }
}

/// The f32 gate math of a step, one kernel over every sample (built as [`super::fast_f32`]'s
/// kernels are: the same bits on every CPU).
mod kernels {
    use super::super::fast_f32::{kernel, sigmoid, tanh};

    kernel!(
        /// One GRU step's gates for every sample (see [`super::Gru`]): from `gi = W_i x + b_i` and
        /// `gh = W_h h + b_h` (`3H × n`, gates `[r; z; n]`) and `h_prev` (`H × n`), writes the
        /// gates, `hn = W_hn h + b_hn` (kept for the backward pass) and the new state.
        gru_gates(hidden: usize, gi: &[f32], gh: &[f32], h_prev: &[f32], gates: &mut [f32], hn: &mut [f32], h: &mut [f32]) {
            let h3 = 3 * hidden;
            let columns = gi.chunks_exact(h3).zip(gh.chunks_exact(h3)).zip(h_prev.chunks_exact(hidden));
            let outputs = gates.chunks_exact_mut(h3).zip(hn.chunks_exact_mut(hidden)).zip(h.chunks_exact_mut(hidden));
            for (((gi, gh), hp), ((gates, hn), h)) in columns.zip(outputs) {
                let (gi_r, rest) = gi.split_at(hidden);
                let (gi_z, gi_n) = rest.split_at(hidden);
                let (gh_r, rest) = gh.split_at(hidden);
                let (gh_z, gh_n) = rest.split_at(hidden);
                let (g_r, rest) = gates.split_at_mut(hidden);
                let (g_z, g_n) = rest.split_at_mut(hidden);
                let inputs = gi_r.iter().zip(gi_z).zip(gi_n).zip(gh_r).zip(gh_z).zip(gh_n).zip(hp);
                let outs = g_r.iter_mut().zip(g_z.iter_mut()).zip(g_n.iter_mut()).zip(hn.iter_mut()).zip(h.iter_mut());
                for (((((((&ir, &iz), &inn), &hr), &hz), &hnn), &hp), ((((r_o, z_o), n_o), hn_o), h_o)) in inputs.zip(outs) {
                    let r = sigmoid(ir + hr);
                    let z = sigmoid(iz + hz);
                    let cand = tanh(inn + r * hnn);
                    *r_o = r;
                    *z_o = z;
                    *n_o = cand;
                    *hn_o = hnn;
                    *h_o = (1.0 - z) * cand + z * hp;
                }
            }
        }
    );

    kernel!(
        /// One GRU step backwards for every sample: with `carry = ∂L/∂h_t` from later steps and
        /// `dh_out` this step's own gradient, writes `∂L/∂gi`, `∂L/∂gh` and replaces `carry` by the
        /// direct path `∂h_t/∂h_{t−1} = z` (the `W_h` path is a GEMM added by the caller).
        gru_gates_backward(hidden: usize, gates: &[f32], hn: &[f32], h_prev: &[f32], dh_out: &[f32], carry: &mut [f32], d_gi: &mut [f32], d_gh: &mut [f32]) {
            let h3 = 3 * hidden;
            let columns = gates.chunks_exact(h3).zip(hn.chunks_exact(hidden)).zip(h_prev.chunks_exact(hidden)).zip(dh_out.chunks_exact(hidden));
            let outputs = carry.chunks_exact_mut(hidden).zip(d_gi.chunks_exact_mut(h3)).zip(d_gh.chunks_exact_mut(h3));
            for ((((gates, hn), hp), dho), ((carry, d_gi), d_gh)) in columns.zip(outputs) {
                let (g_r, rest) = gates.split_at(hidden);
                let (g_z, g_n) = rest.split_at(hidden);
                let (di_r, rest) = d_gi.split_at_mut(hidden);
                let (di_z, di_n) = rest.split_at_mut(hidden);
                let (dh_r, rest) = d_gh.split_at_mut(hidden);
                let (dh_z, dh_n) = rest.split_at_mut(hidden);
                let inputs = g_r.iter().zip(g_z).zip(g_n).zip(hn).zip(hp).zip(dho);
                let outs = carry.iter_mut().zip(di_r.iter_mut()).zip(di_z.iter_mut()).zip(di_n.iter_mut()).zip(dh_r.iter_mut()).zip(dh_z.iter_mut()).zip(dh_n.iter_mut());
                for ((((((&r, &z), &cand), &hn), &hp), &dho), ((((((c, ir), iz), inn), hr), hz), hnn)) in inputs.zip(outs) {
                    let dh = *c + dho;
                    let d_an = dh * (1.0 - z) * (1.0 - cand * cand);
                    let d_ar = d_an * hn * r * (1.0 - r);
                    let d_az = dh * (hp - cand) * z * (1.0 - z);
                    *ir = d_ar;
                    *iz = d_az;
                    *inn = d_an;
                    *hr = d_ar;
                    *hz = d_az;
                    *hnn = d_an * r;
                    *c = dh * z;
                }
            }
        }
    );
}
