//! Fully connected layer: `y = W x + b`.
//!
//! Shapes (column-major, one column per sample): `x` is `in × n`, `W` is `out × in`, `b` is
//! `out`, `y` is `out × n`. Backward, for an upstream gradient `dy`:
//! `dW = dy · xᵀ`, `db = dy · 1`, `dx = Wᵀ · dy` (the parameter gradient is written, not added,
//! so no caller zeroes it first).

use super::Scalar;
use super::activation::Activation;
use super::fast_f32;
use super::optim::AdamPass;
use super::params::{ParamKind, ParamLayout};
use super::scalar::{Fused, Mat, MatMut, as_f32, as_f32_mut, product};

/// `g += Σ_columns m` for a column-major `m` with `g.len()` rows: the gradient of a bias
/// broadcast over the columns.
pub(crate) fn add_column_sums<T: Scalar>(m: &[T], g: &mut [T]) {
    if let (Some(m), Some(g)) = (as_f32(m), as_f32_mut(g)) {
        return fast_f32::add_column_sums(m, g);
    }
    for col in m.chunks_exact(g.len()) {
        for (g, &x) in g.iter_mut().zip(col) {
            *g += x;
        }
    }
}

/// What a backward pass continues into below a layer: the layer below, whose activation
/// `f` produced this layer's input `x = f(z)`.
pub enum Through<'a, T> {
    /// Nothing: this is the network's input layer (no `dx`).
    Input,
    /// `dx = (Wᵀ dy) ⊙ f'(z)` into its own buffer, given the slope `f` kept.
    Into(Activation, &'a [T], &'a mut [T]),
    /// The same written over the kept slope (each element read just before it is
    /// overwritten). A training step then touches one buffer per layer fewer; only for layers
    /// at most [`Linear::IN_PLACE_MAX_OUT`] wide and activations that keep a slope.
    OverSlope(Activation, &'a mut [T]),
}

/// A linear layer: where its weight and bias sit in a flat parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Linear {
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// Offset of `W` (`out × in`, column-major).
    pub w: usize,
    /// Offset of `b`.
    pub b: usize,
}

impl Linear {
    /// The widest layer whose `dx` may be written over the slope below it
    /// ([`Through::OverSlope`]): `dx = Wᵀ dy` sums over the layer's outputs, and a deeper sum
    /// takes more than one pass over `dx`.
    pub const IN_PLACE_MAX_OUT: usize = super::gemm::SINGLE_PASS_DEPTH;

    /// Adds a layer's tensors (`{name}.weight`, `{name}.bias`) to `layout`.
    pub fn new(
        layout: &mut ParamLayout,
        name: &str,
        layer: usize,
        in_dim: usize,
        out_dim: usize,
    ) -> Self {
        let w = layout.push(
            format!("{name}.weight"),
            ParamKind::Weight,
            &[out_dim, in_dim],
            Some(layer),
        );
        let b = layout.push(format!("{name}.bias"), ParamKind::Bias, &[out_dim], Some(layer));
        Self { in_dim, out_dim, w, b }
    }

    /// Where `W` sits in the flat parameter vector.
    fn weight_range(&self) -> std::ops::Range<usize> {
        self.w..self.w + self.out_dim * self.in_dim
    }

    /// The weight matrix as a view into `p`.
    pub fn weight<'a, T: Scalar>(&self, p: &'a [T]) -> Mat<'a, T> {
        Mat::col_major(&p[self.weight_range()], self.out_dim, self.in_dim)
    }

    /// `y = W x + b` for `n` samples.
    pub fn forward<T: Scalar>(&self, p: &[T], x: &[T], n: usize, y: &mut [T]) {
        self.product_with_bias(p, x, n, Fused::None, y);
    }

    /// `y = f(W x + b)` for `n` samples, and what the backward pass needs besides `y`: the
    /// slope `f'(W x + b)` into `slope` if the activation [needs it](Activation::needs_slope)
    /// (otherwise `slope` is not touched and may be empty). One pass: the activation and its
    /// slope are computed in the product's store.
    pub fn forward_activated<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        n: usize,
        f: Activation,
        slope: &mut [T],
        y: &mut [T],
    ) {
        let fused = if f.needs_slope() {
            Fused::WithSlope(f, &mut slope[..self.out_dim * n])
        } else {
            Fused::Apply(f)
        };
        self.product_with_bias(p, x, n, fused, y);
    }

    /// `y = f(W x + b)` for `n` samples, without keeping `W x + b` (inference).
    pub fn forward_apply<T: Scalar>(&self, p: &[T], x: &[T], n: usize, f: Activation, y: &mut [T]) {
        self.product_with_bias(p, x, n, Fused::Apply(f), y);
    }

    /// `out = W x + b`, then the fused step.
    fn product_with_bias<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        n: usize,
        fused: Fused<'_, T>,
        out: &mut [T],
    ) {
        let bias = &p[self.b..self.b + self.out_dim];
        let x = Mat::col_major(x, self.in_dim, n);
        let mut out = MatMut::col_major(&mut out[..self.out_dim * n], self.out_dim, n);
        product(T::one(), self.weight(p), x, T::zero(), Some(bias), fused, &mut out);
    }

    /// Writes `dW = dy xᵀ` and `db = Σ dy` into `g`, and `dx = Wᵀ dy` if asked.
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        dy: &[T],
        n: usize,
        g: &mut [T],
        dx: Option<&mut [T]>,
    ) {
        self.param_gradient(x, dy, n, g);
        if let Some(dx) = dx {
            self.backward_input(p, dy, n, dx);
        }
    }

    /// As [`Linear::backward`], with `dx` continued through the activation that produced
    /// `x`: `dx = (Wᵀ dy) ⊙ f'(z)`, given `x = f(z)` and the slope that layer kept (see
    /// [`Linear::forward_activated`]); one pass over `dx`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward_through<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        dy: &[T],
        n: usize,
        g: &mut [T],
        f: Activation,
        slope: &[T],
        dx: &mut [T],
    ) {
        self.param_gradient(x, dy, n, g);
        self.backward_input_through(p, dy, n, f, x, slope, dx);
    }

    /// `dx = (Wᵀ dy) ⊙ f'(z)` only, given the previous layer's `x = f(z)` and kept slope.
    #[allow(clippy::too_many_arguments)]
    pub fn backward_input_through<T: Scalar>(
        &self,
        p: &[T],
        dy: &[T],
        n: usize,
        f: Activation,
        x: &[T],
        slope: &[T],
        dx: &mut [T],
    ) {
        self.input_gradient(p, dy, n, Fused::Slope(f, x, slope), dx);
    }

    /// `dx = Wᵀ dy` into `dx`, then the fused step (every form of the input gradient).
    fn input_gradient<T: Scalar>(
        &self,
        p: &[T],
        dy: &[T],
        n: usize,
        fused: Fused<'_, T>,
        dx: &mut [T],
    ) {
        let dy = Mat::col_major(dy, self.out_dim, n);
        let mut dx = MatMut::col_major(&mut dx[..self.in_dim * n], self.in_dim, n);
        product(T::one(), self.weight(p).t(), dy, T::zero(), None, fused, &mut dx);
    }

    /// As [`Linear::backward_through`] (or, at the [input](Through::Input), [`Linear::backward`]
    /// without `dx`), and Adam's step of this layer's parameters in the same pass: `dx` first
    /// (it reads `W`), then `dW` with `W`'s update in the product's store, then `b`'s. The
    /// parameters, moments and `dx` come out as from the backward pass and an
    /// [`AdamPass::update`] of the layer, bit for bit, and so does `b`'s gradient in `g`; `W`'s
    /// gradient is consumed in the store and not written (`g`'s `W` range is left as it was).
    ///
    /// # Panics
    /// If `through` is [`Through::OverSlope`] and the layer is wider than
    /// [`Linear::IN_PLACE_MAX_OUT`] or the activation keeps no slope.
    #[allow(clippy::too_many_arguments)]
    pub fn backward_step<T: Scalar>(
        &self,
        p: &mut [T],
        x: &[T],
        dy: &[T],
        n: usize,
        g: &mut [T],
        through: Through<'_, T>,
        adam: &mut AdamPass<'_, T>,
    ) {
        match through {
            Through::Input => {}
            Through::Into(f, slope, dx) => self.backward_input_through(p, dy, n, f, x, slope, dx),
            Through::OverSlope(f, slope) => {
                self.input_gradient(p, dy, n, Fused::SlopeInPlace(f, x), slope)
            }
        }
        let w = self.weight_range();
        let fused = Fused::Adam(&mut p[w.clone()], adam.fused(w));
        self.weight_gradient(x, dy, n, fused, g);
        self.bias_gradient(dy, n, g);
        adam.update(self.b..self.b + self.out_dim, p, g);
    }

    /// `dW = dy xᵀ` and `db = Σ dy` into `g`.
    fn param_gradient<T: Scalar>(&self, x: &[T], dy: &[T], n: usize, g: &mut [T]) {
        self.weight_gradient(x, dy, n, Fused::None, g);
        self.bias_gradient(dy, n, g);
    }

    /// `dW = dy xᵀ` into `g`, then the fused step.
    fn weight_gradient<T: Scalar>(
        &self,
        x: &[T],
        dy: &[T],
        n: usize,
        fused: Fused<'_, T>,
        g: &mut [T],
    ) {
        let dy_m = Mat::col_major(dy, self.out_dim, n);
        let x_m = Mat::col_major(x, self.in_dim, n);
        let gw = &mut g[self.weight_range()];
        let gw = &mut MatMut::col_major(gw, self.out_dim, self.in_dim);
        product(T::one(), dy_m, x_m.t(), T::zero(), None, fused, gw);
    }

    /// `db = Σ dy` into `g`.
    fn bias_gradient<T: Scalar>(&self, dy: &[T], n: usize, g: &mut [T]) {
        let gb = &mut g[self.b..self.b + self.out_dim];
        gb.fill(T::zero());
        add_column_sums(&dy[..self.out_dim * n], gb);
    }

    /// Writes `dx = Wᵀ dy` only: the input gradient without the parameter gradient.
    pub fn backward_input<T: Scalar>(&self, p: &[T], dy: &[T], n: usize, dx: &mut [T]) {
        self.input_gradient(p, dy, n, Fused::None, dx);
    }

    /// Per-sample `⟨∂L_r/∂θ, v⟩` of this layer, added into `out[r]`: with `δ = dy`,
    /// `⟨δ_r x_rᵀ, V_W⟩ + ⟨δ_r, v_b⟩ = δ_rᵀ (V_W x_r + v_b)`. `scratch` holds `out × n` values.
    pub fn sample_dots<T: Scalar>(
        &self,
        v: &[T],
        x: &[T],
        dy: &[T],
        n: usize,
        scratch: &mut [T],
        out: &mut [T],
    ) {
        // scratch = V_W x + v_b: the layer's forward pass with v as its parameters.
        self.forward(v, x, n, scratch);
        for r in 0..n {
            let s = &scratch[r * self.out_dim..(r + 1) * self.out_dim];
            let d = &dy[r * self.out_dim..(r + 1) * self.out_dim];
            out[r] += s.iter().zip(d).fold(T::zero(), |acc, (&s, &d)| acc + s * d);
        }
    }
}
