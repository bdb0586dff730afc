//! Multi-layer perceptron: linear layers with a hidden activation between them.
//!
//! `a₀ = x`, `z_l = W_l a_l + b_l`, `a_{l+1} = f(z_l)` for hidden layers and
//! `y = f_out(z_{L−1})`. The forward pass keeps every `z_l` and `a_l` in an [`MlpCache`] so
//! the backward pass can run; its buffers grow to the largest batch seen and are reused, so a
//! steady-state step allocates nothing.

use rand::Rng;

use super::Scalar;
use super::activation::Activation;
use super::init::Init;
use super::linear::{Linear, Through};
use super::optim::AdamPass;
use super::params::ParamLayout;

/// An MLP's structure; its parameters live in a flat vector laid out by [`Mlp::layout`].
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    layers: Vec<Linear>,
    hidden: Activation,
    output: Activation,
    layout: ParamLayout,
}

/// Forward values of one batch, for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct MlpCache<T> {
    n: usize,
    x: Vec<T>,
    /// Slopes `f'(z)` per layer, kept only where the activation needs them
    /// ([`Activation::needs_slope`]; empty elsewhere).
    slope: Vec<Vec<T>>,
    /// Post-activations per layer (the last is the output).
    a: Vec<Vec<T>>,
    /// Gradients w.r.t. the pre-activations per layer, after `backward`.
    delta: Vec<Vec<T>>,
}

impl<T: Scalar> MlpCache<T> {
    /// The batch size of the last forward pass.
    pub fn batch(&self) -> usize {
        self.n
    }

    /// The output of the last forward pass (`out × n`).
    pub fn output(&self) -> &[T] {
        self.a.last().map_or(&[][..], |a| &a[..])
    }

    /// `∂L/∂z_l` of every sample after `backward` (`out_l × n`).
    pub fn delta(&self, layer: usize) -> &[T] {
        &self.delta[layer]
    }

    /// Keeps only the samples `columns` of the last forward pass, in that order, as if the
    /// forward pass had seen just them: a backward pass then costs their share alone (SAC's
    /// actor loss sends each sample's gradient through only the critic attaining the minimum).
    /// Each kept sample's values move unchanged, so a backward pass gives them the gradients
    /// it gives them in the whole batch. Deltas are dropped; buffers keep their capacity.
    ///
    /// # Panics
    /// If `columns` is not strictly increasing or names a sample past the batch.
    pub fn keep_columns(&mut self, columns: &[usize]) {
        let n = self.n;
        assert!(
            columns.windows(2).all(|w| w[0] < w[1]) && columns.last().is_none_or(|&c| c < n),
            "keep_columns: columns must increase strictly and stay below the batch of {n}"
        );
        let buffers = std::iter::once(&mut self.x).chain(&mut self.slope).chain(&mut self.a);
        for buf in buffers.filter(|b| !b.is_empty()) {
            let width = buf.len() / n;
            // Column `c ≥ j` moves down to `j`: nothing is overwritten before it is read.
            for (j, &c) in columns.iter().enumerate() {
                if c != j {
                    buf.copy_within(c * width..(c + 1) * width, j * width);
                }
            }
            buf.truncate(columns.len() * width);
        }
        for d in &mut self.delta {
            d.clear();
        }
        self.n = columns.len();
    }
}

/// Reusable buffers of [`Mlp::predict`].
#[derive(Debug, Clone, Default)]
pub struct PredictScratch<T> {
    a: Vec<T>,
    b: Vec<T>,
}

/// Sizes a reusable buffer (growing keeps its capacity, so steady state allocates nothing).
pub(crate) fn fit<T: Scalar>(v: &mut Vec<T>, len: usize) {
    v.resize(len, T::zero());
}

impl Mlp {
    /// An MLP with widths `dims = [in, h₁, …, out]`; parameters named `layer{l}.weight/bias`.
    ///
    /// # Panics
    /// If `dims` has fewer than two entries.
    pub fn new(dims: &[usize], hidden: Activation, output: Activation) -> Self {
        assert!(dims.len() >= 2, "an MLP needs at least input and output widths, got {dims:?}");
        let mut layout = ParamLayout::new();
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(l, d)| Linear::new(&mut layout, &format!("layer{l}"), l, d[0], d[1]))
            .collect();
        Self { layers, hidden, output, layout }
    }

    /// Where every tensor sits in the flat parameter vector.
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.layout.len()
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.layers[0].in_dim
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].out_dim
    }

    /// The layers in order.
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// Multiply–adds of one forward pass for `n` samples (×2 for FLOPs).
    pub fn forward_macs(&self, n: usize) -> usize {
        self.layers.iter().map(|l| l.in_dim * l.out_dim * n).sum()
    }

    /// Draws fresh parameters; the last layer's bias is set to `last_bias` if given.
    pub fn init<T: Scalar>(
        &self,
        p: &mut [T],
        init: Init,
        last_bias: Option<f64>,
        rng: &mut dyn Rng,
    ) {
        for l in &self.layers {
            let (w, rest) = p[l.w..].split_at_mut(l.out_dim * l.in_dim);
            let b_start = l.b - (l.w + l.out_dim * l.in_dim);
            init.fill(w, &mut rest[b_start..b_start + l.out_dim], l.in_dim, l.out_dim, rng);
        }
        if let (Some(v), Some(last)) = (last_bias, self.layers.last()) {
            p[last.b..last.b + last.out_dim].fill(T::of(v));
        }
    }

    fn activation(&self, layer: usize) -> Activation {
        if layer + 1 == self.layers.len() { self.output } else { self.hidden }
    }

    /// Runs `n` samples (`x` is `in × n`, column-major) and returns the output (`out × n`).
    pub fn forward<'c, T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        n: usize,
        cache: &'c mut MlpCache<T>,
    ) -> &'c [T] {
        let layers = self.layers.len();
        cache.n = n;
        cache.slope.resize_with(layers, Vec::new);
        cache.a.resize_with(layers, Vec::new);
        cache.delta.resize_with(layers, Vec::new);
        fit(&mut cache.x, self.in_dim() * n);
        cache.x.copy_from_slice(&x[..self.in_dim() * n]);
        for (l, layer) in self.layers.iter().enumerate() {
            let f = self.activation(l);
            fit(&mut cache.slope[l], if f.needs_slope() { layer.out_dim * n } else { 0 });
            fit(&mut cache.a[l], layer.out_dim * n);
            let (done, rest) = cache.a.split_at_mut(l);
            let input = if l == 0 { &cache.x[..] } else { &done[l - 1][..] };
            layer.forward_activated(p, input, n, f, &mut cache.slope[l], &mut rest[0]);
        }
        cache.output()
    }

    /// Backpropagates `dy = ∂L/∂y` (`out × n`) through the last forward pass: writes `∂L/∂θ`
    /// into `g` (every value of the MLP's layout) and `∂L/∂x` into `dx` if asked.
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        cache: &mut MlpCache<T>,
        dy: &[T],
        g: &mut [T],
        dx: Option<&mut [T]>,
    ) {
        let mut dx = dx;
        self.backprop(cache, dy, false, |layer, input, d_out, n, through| match through {
            Through::Into(f, slope, d_in) => {
                layer.backward_through(p, input, d_out, n, g, f, slope, d_in)
            }
            Through::Input => layer.backward(p, input, d_out, n, g, dx.take()),
            Through::OverSlope(..) => unreachable!("backprop without over_slope gave one"),
        });
    }

    /// As [`Mlp::backward`] (without `∂L/∂x`), and Adam's step of every parameter of the MLP
    /// inside the same pass, each weight matrix's in the store of the product that computes
    /// its gradient ([`Linear::backward_step`]). `adam` optimises all of `p`, which may hold
    /// more than the MLP (a Gaussian MLP's head follows it); values past the MLP's are left to
    /// the caller. Bit for bit the backward pass followed by [`AdamPass::update`] of the MLP's
    /// parameters, without a pass of its own over the gradient, with two savings of memory
    /// traffic: the weight matrices' gradients are not written to `g` (the biases' are), and
    /// a hidden layer's delta is written over its kept slope, so the cache's deltas are right
    /// afterwards but its slopes are spent (the parameters moved: a new forward pass is due).
    ///
    /// # Panics
    /// If `adam` does not optimise a vector of `p`'s length (before any parameter moves).
    pub fn backward_step<T: Scalar>(
        &self,
        p: &mut [T],
        cache: &mut MlpCache<T>,
        dy: &[T],
        g: &mut [T],
        adam: &mut AdamPass<'_, T>,
    ) {
        assert!(
            adam.len() == p.len() && g.len() == p.len() && p.len() >= self.num_params(),
            "backward_step: Adam over {} values, p {}, g {}, the MLP needs {}",
            adam.len(),
            p.len(),
            g.len(),
            self.num_params()
        );
        self.backprop(cache, dy, true, |layer, input, d_out, n, through| {
            layer.backward_step(p, input, d_out, n, g, through, adam)
        });
    }

    /// The backward pass's walk from the output layer down: `dy` into the output layer's
    /// delta through its activation, then `layer_step(layer, x, δ, n, through)` for each layer,
    /// `through` holding the activation, kept slope and delta of the layer below. With
    /// `over_slope`, a delta is written over the slope it consumes where it can be
    /// ([`Through::OverSlope`]) and the two buffers trade places: the cache's deltas are right
    /// afterwards and its slopes are spent.
    fn backprop<T: Scalar>(
        &self,
        cache: &mut MlpCache<T>,
        dy: &[T],
        over_slope: bool,
        mut layer_step: impl FnMut(&Linear, &[T], &[T], usize, Through<'_, T>),
    ) {
        let n = cache.n;
        let last = self.layers.len() - 1;
        fit(&mut cache.delta[last], self.out_dim() * n);
        cache.delta[last].copy_from_slice(&dy[..self.out_dim() * n]);
        self.activation(last).backward(&cache.a[last], &cache.slope[last], &mut cache.delta[last]);
        for l in (0..=last).rev() {
            let layer = &self.layers[l];
            let input = if l == 0 { &cache.x[..] } else { &cache.a[l - 1][..] };
            if l == 0 {
                layer_step(layer, input, &cache.delta[0], n, Through::Input);
                continue;
            }
            let f = self.activation(l - 1);
            if over_slope && f.needs_slope() && layer.out_dim <= Linear::IN_PLACE_MAX_OUT {
                let slope = &mut cache.slope[l - 1][..];
                layer_step(layer, input, &cache.delta[l], n, Through::OverSlope(f, slope));
                // The slope's buffer now holds the delta: trade places, so `delta` is right.
                // The delta's buffer, the next forward pass's slope, is sized now: the step
                // after the first allocates nothing.
                fit(&mut cache.delta[l - 1], layer.in_dim * n);
                std::mem::swap(&mut cache.slope[l - 1], &mut cache.delta[l - 1]);
            } else {
                let (below, above) = cache.delta.split_at_mut(l);
                let d_below = &mut below[l - 1];
                fit(d_below, layer.in_dim * n);
                let through = Through::Into(f, &cache.slope[l - 1][..], &mut d_below[..]);
                layer_step(layer, input, &above[0], n, through);
            }
        }
    }

    /// Backpropagates `dy` to the input only (`dx`, `in × n`), skipping the parameter
    /// gradient: SAC's actor loss differentiates through the critics without training them.
    pub fn backward_input<T: Scalar>(
        &self,
        p: &[T],
        cache: &mut MlpCache<T>,
        dy: &[T],
        dx: &mut [T],
    ) {
        let n = cache.n;
        let last = self.layers.len() - 1;
        fit(&mut cache.delta[last], self.out_dim() * n);
        cache.delta[last].copy_from_slice(&dy[..self.out_dim() * n]);
        self.activation(last).backward(&cache.a[last], &cache.slope[last], &mut cache.delta[last]);
        for l in (1..=last).rev() {
            let (below, above) = cache.delta.split_at_mut(l);
            let d_below = &mut below[l - 1];
            fit(d_below, self.layers[l].in_dim * n);
            let (f, a, slope) = (self.activation(l - 1), &cache.a[l - 1], &cache.slope[l - 1]);
            self.layers[l].backward_input_through(p, &above[0], n, f, a, slope, d_below);
        }
        self.layers[0].backward_input(p, &cache.delta[0], n, dx);
    }

    /// Inference without a backward pass: the batch is cut into chunks that stay in cache, and
    /// no pre-activations are kept. Writes `out × n` outputs into `out`.
    pub fn predict<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        n: usize,
        out: &mut [T],
        scratch: &mut PredictScratch<T>,
    ) {
        const CHUNK: usize = 256;
        let widest = self.layers.iter().map(|l| l.out_dim).max().unwrap_or(0);
        for b in [&mut scratch.a, &mut scratch.b] {
            fit(b, widest * CHUNK);
        }
        let (in_dim, out_dim) = (self.in_dim(), self.out_dim());
        for start in (0..n).step_by(CHUNK) {
            let c = CHUNK.min(n - start);
            for (l, layer) in self.layers.iter().enumerate() {
                let input =
                    if l == 0 { &x[start * in_dim..(start + c) * in_dim] } else { &scratch.a[..] };
                let dst = if l + 1 == self.layers.len() {
                    &mut out[start * out_dim..(start + c) * out_dim]
                } else {
                    &mut scratch.b[..layer.out_dim * c]
                };
                layer.forward_apply(p, input, c, self.activation(l), dst);
                std::mem::swap(&mut scratch.a, &mut scratch.b);
            }
        }
    }

    /// Per-sample `⟨∂L_r/∂θ, v⟩` after `backward`, for a direction `v` in parameter space;
    /// added into `out[r]`. `scratch` is resized as needed. This is the kernel of the
    /// meta-gradient: per-set dot products without per-set gradients.
    pub fn sample_dots<T: Scalar>(
        &self,
        v: &[T],
        cache: &MlpCache<T>,
        scratch: &mut Vec<T>,
        out: &mut [T],
    ) {
        let n = cache.n;
        for (l, layer) in self.layers.iter().enumerate() {
            fit(scratch, layer.out_dim * n);
            let input = if l == 0 { &cache.x[..] } else { &cache.a[l - 1][..] };
            layer.sample_dots(v, input, &cache.delta[l], n, scratch, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    use super::*;

    /// The input gradient of the kept samples equals theirs in the whole batch, bit for bit,
    /// for activations with and without a kept slope, and for an empty selection.
    #[test]
    fn kept_columns_backpropagate_as_in_the_whole_batch() {
        let mut rng = StdRng::seed_from_u64(7);
        for hidden in [Activation::Relu, Activation::Silu] {
            let (n, dims) = (37, [14, 64, 48, 1]);
            let mlp = Mlp::new(&dims, hidden, Activation::Identity);
            let mut p = vec![0.0f32; mlp.num_params()];
            mlp.init(&mut p, Init::TorchDefault, None, &mut rng);
            let x: Vec<f32> = (0..dims[0] * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let dy: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut whole = MlpCache::default();
            mlp.forward(&p, &x, n, &mut whole);
            let mut dx_whole = vec![0.0; dims[0] * n];
            mlp.backward_input(&p, &mut whole, &dy, &mut dx_whole);
            for columns in [vec![0, 3, 4, 20, 36], (0..n).collect(), vec![]] {
                let mut kept = MlpCache::default();
                mlp.forward(&p, &x, n, &mut kept);
                kept.keep_columns(&columns);
                assert_eq!(kept.batch(), columns.len());
                let dy_kept: Vec<f32> = columns.iter().map(|&c| dy[c]).collect();
                let mut dx = vec![0.0; dims[0] * columns.len()];
                mlp.backward_input(&p, &mut kept, &dy_kept, &mut dx);
                for (j, &c) in columns.iter().enumerate() {
                    let w = dims[0];
                    assert_eq!(dx[j * w..(j + 1) * w], dx_whole[c * w..(c + 1) * w], "{hidden:?}");
                }
            }
        }
    }
}
