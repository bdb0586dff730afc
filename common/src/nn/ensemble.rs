//! Gaussian MLPs and ensembles of them (the PETS/MBPO dynamics model).
//!
//! A [`GaussianMlp`] is an MLP whose `2D` outputs go through a [`GaussianHead`]; its layout is
//! the MLP's tensors followed by the head's bounds. An [`Ensemble`] holds `B` members back to
//! back in one flat vector (member `b` at `b · P`), evaluated member by member: each member's
//! rows are contiguous, either given grouped ([`Ensemble::forward_grouped`]) or gathered by a
//! member index per row ([`Ensemble::forward_indexed`]).

use std::ops::Range;

use rand::Rng;

use super::Scalar;
use super::activation::Activation;
use super::gaussian::GaussianHead;
use super::init::Init;
use super::mlp::{Mlp, MlpCache, PredictScratch};
use super::optim::Adam;
use super::params::ParamLayout;

/// An MLP with a Gaussian output head: `x ↦ (μ, logvar)`, each `D` wide.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianMlp {
    mlp: Mlp,
    head: GaussianHead,
    layout: ParamLayout,
}

/// Forward values of a [`GaussianMlp`] for one batch.
#[derive(Debug, Clone, Default)]
pub struct GaussianCache<T> {
    /// The MLP's cache (its output is the raw `[μ, ρ]`).
    pub mlp: MlpCache<T>,
    /// `μ`, `D × n`.
    pub mean: Vec<T>,
    /// Bounded log-variance, `D × n`.
    pub logvar: Vec<T>,
    d_raw: Vec<T>,
}

impl GaussianMlp {
    /// `in_dim → hidden… → (μ, logvar)` of width `out_dim`, with `activation` between layers.
    pub fn new(in_dim: usize, hidden: &[usize], out_dim: usize, activation: Activation) -> Self {
        let dims: Vec<usize> =
            std::iter::once(in_dim).chain(hidden.iter().copied()).chain([2 * out_dim]).collect();
        let mlp = Mlp::new(&dims, activation, Activation::Identity);
        let mut layout = mlp.layout().clone();
        let head = GaussianHead::new(&mut layout, out_dim);
        Self { mlp, head, layout }
    }

    /// The parameter layout (MLP tensors, then `max_logvar`, `min_logvar`).
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.layout.len()
    }

    /// The MLP body.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// The output head.
    pub fn head(&self) -> &GaussianHead {
        &self.head
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.mlp.in_dim()
    }

    /// Output width `D`.
    pub fn out_dim(&self) -> usize {
        self.head.dim
    }

    /// Fresh weights and the head's initial bounds.
    pub fn init<T: Scalar>(&self, p: &mut [T], init: Init, rng: &mut dyn Rng) {
        self.mlp.init(p, init, None, rng);
        self.head.init(p);
    }

    /// `μ` and `logvar` of `n` samples into `cache.mean` / `cache.logvar`.
    pub fn forward<T: Scalar>(&self, p: &[T], x: &[T], n: usize, cache: &mut GaussianCache<T>) {
        let d = self.out_dim();
        cache.mean.resize(d * n, T::zero());
        cache.logvar.resize(d * n, T::zero());
        let raw = self.mlp.forward(p, x, n, &mut cache.mlp);
        self.head.forward(p, raw, n, &mut cache.mean, &mut cache.logvar);
    }

    /// Inference: `μ` and `logvar` (each `D × n`) of `n` samples, without a backward cache.
    pub fn predict<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        n: usize,
        mean: &mut [T],
        logvar: &mut [T],
        scratch: &mut PredictScratch<T>,
        raw: &mut Vec<T>,
    ) {
        raw.resize(2 * self.out_dim() * n, T::zero());
        self.mlp.predict(p, x, n, raw, scratch);
        self.head.forward(p, raw, n, mean, logvar);
    }

    /// Backpropagates `∂L/∂μ`, `∂L/∂logvar` (each `D × n`) into `g`.
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        cache: &mut GaussianCache<T>,
        d_mean: &[T],
        d_logvar: &[T],
        g: &mut [T],
    ) {
        let n = cache.mlp.batch();
        cache.d_raw.resize(2 * self.out_dim() * n, T::zero());
        self.head.backward(p, cache.mlp.output(), n, d_mean, d_logvar, g, &mut cache.d_raw);
        self.mlp.backward(p, &mut cache.mlp, &cache.d_raw, g, None);
    }

    /// One training step from the last forward pass: the backward pass of `∂L/∂μ`,
    /// `∂L/∂logvar` plus the bounds' penalty `coef · (Σ max_logvar − Σ min_logvar)` into `g`,
    /// and Adam's step of every parameter, the MLP's inside its backward pass
    /// ([`Mlp::backward_step`]). Returns the penalty. Bit for bit [`GaussianMlp::backward`],
    /// [`GaussianHead::bound_penalty`] and [`Adam::step`] in turn, without the optimiser's
    /// pass over the gradient; `g` receives every gradient but the weight matrices' (see
    /// [`Mlp::backward_step`], which also spends the cache's slopes).
    ///
    /// # Panics
    /// If `p`, `g` or `adam` is not of this network's length (before anything changes).
    pub fn backward_step<T: Scalar>(
        &self,
        p: &mut [T],
        cache: &mut GaussianCache<T>,
        (d_mean, d_logvar): (&[T], &[T]),
        coef: T,
        g: &mut [T],
        adam: &mut Adam<T>,
    ) -> T {
        let len = self.num_params();
        assert!(
            p.len() == len && g.len() == len && adam.len() == len,
            "backward_step: the network has {len} parameters; p {}, g {}, Adam over {}",
            p.len(),
            g.len(),
            adam.len()
        );
        let n = cache.mlp.batch();
        cache.d_raw.resize(2 * self.out_dim() * n, T::zero());
        self.head.backward(p, cache.mlp.output(), n, d_mean, d_logvar, g, &mut cache.d_raw);
        let penalty = self.head.bound_penalty(p, coef, g);
        let mut pass = adam.begin_step();
        self.mlp.backward_step(p, &mut cache.mlp, &cache.d_raw, g, &mut pass);
        // The head's bounds follow the MLP's tensors in the layout.
        pass.update(self.mlp.num_params()..self.num_params(), p, g);
        penalty
    }
}

/// `B` Gaussian MLPs of one shape in one flat parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Ensemble {
    member: GaussianMlp,
    members: usize,
    layout: ParamLayout,
}

impl Ensemble {
    /// `members` copies of `member`; tensors are named `member{b}.…`.
    pub fn new(member: GaussianMlp, members: usize) -> Self {
        let mut layout = ParamLayout::new();
        for b in 0..members {
            layout.append(&format!("member{b}."), member.layout());
        }
        Self { member, members, layout }
    }

    /// The shape of each member.
    pub fn member(&self) -> &GaussianMlp {
        &self.member
    }

    /// Number of members `B`.
    pub fn members(&self) -> usize {
        self.members
    }

    /// The whole layout (all members).
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// Number of parameters of all members.
    pub fn num_params(&self) -> usize {
        self.layout.len()
    }

    /// Member `b`'s range in the flat vector.
    pub fn range(&self, b: usize) -> Range<usize> {
        let p = self.member.num_params();
        b * p..(b + 1) * p
    }

    /// Independent initialisation of every member from one stream.
    pub fn init<T: Scalar>(&self, p: &mut [T], init: Init, rng: &mut dyn Rng) {
        for b in 0..self.members {
            self.member.init(&mut p[self.range(b)], init, rng);
        }
    }

    /// Runs member `b` on `counts[b]` rows each; `x` holds the rows grouped by member in order
    /// (`in × Σ counts`). `caches[b]` receives member `b`'s outputs.
    pub fn forward_grouped<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        counts: &[usize],
        caches: &mut Vec<GaussianCache<T>>,
    ) {
        assert_eq!(counts.len(), self.members, "one row count per member");
        caches.resize_with(self.members, GaussianCache::default);
        let in_dim = self.member.in_dim();
        let mut at = 0;
        for (b, &n) in counts.iter().enumerate() {
            self.member.forward(
                &p[self.range(b)],
                &x[at * in_dim..(at + n) * in_dim],
                n,
                &mut caches[b],
            );
            at += n;
        }
    }

    /// Inference of member `b` on `counts[b]` rows each (rows grouped by member, as in
    /// [`Ensemble::forward_grouped`]); `mean` and `logvar` (`D × Σ counts`) follow the rows.
    pub fn predict_grouped<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        counts: &[usize],
        mean: &mut [T],
        logvar: &mut [T],
        scratch: &mut PredictScratch<T>,
        raw: &mut Vec<T>,
    ) {
        assert_eq!(counts.len(), self.members, "one row count per member");
        let (in_dim, d) = (self.member.in_dim(), self.member.out_dim());
        let mut at = 0;
        for (b, &n) in counts.iter().enumerate() {
            let rows = at..at + n;
            self.member.predict(
                &p[self.range(b)],
                &x[rows.start * in_dim..rows.end * in_dim],
                n,
                &mut mean[rows.start * d..rows.end * d],
                &mut logvar[rows.start * d..rows.end * d],
                scratch,
                raw,
            );
            at += n;
        }
    }

    /// Backpropagates every member's output gradients (`d_mean[b]`, `d_logvar[b]`, laid out like
    /// `caches[b]`) into `g` (all members).
    pub fn backward_grouped<T: Scalar>(
        &self,
        p: &[T],
        caches: &mut [GaussianCache<T>],
        d_mean: &[Vec<T>],
        d_logvar: &[Vec<T>],
        g: &mut [T],
    ) {
        for b in 0..self.members {
            let r = self.range(b);
            self.member.backward(
                &p[r.clone()],
                &mut caches[b],
                &d_mean[b],
                &d_logvar[b],
                &mut g[r],
            );
        }
    }

    /// Evaluates row `r` of `x` (`in × n`) with member `member_of_row[r]`: rows are gathered per
    /// member, run, and scattered back into `mean` / `logvar` (`D × n`). `scratch` holds the
    /// gathered inputs and caches between calls.
    #[allow(clippy::too_many_arguments)]
    pub fn forward_indexed<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        member_of_row: &[usize],
        mean: &mut [T],
        logvar: &mut [T],
        scratch: &mut IndexedScratch<T>,
    ) {
        let (in_dim, d, n) = (self.member.in_dim(), self.member.out_dim(), member_of_row.len());
        scratch.counts.clear();
        scratch.counts.resize(self.members, 0);
        for &b in member_of_row {
            assert!(b < self.members, "member index {b} out of range (B = {})", self.members);
            scratch.counts[b] += 1;
        }
        // Stable counting sort of the rows by member.
        scratch.start.clear();
        scratch.start.extend(scratch.counts.iter().scan(0, |s, &c| {
            let at = *s;
            *s += c;
            Some(at)
        }));
        scratch.order.resize(n, 0);
        scratch.next.clone_from(&scratch.start);
        for (r, &b) in member_of_row.iter().enumerate() {
            scratch.order[scratch.next[b]] = r;
            scratch.next[b] += 1;
        }
        scratch.x.resize(in_dim * n, T::zero());
        for (slot, &r) in scratch.order.iter().enumerate() {
            scratch.x[slot * in_dim..(slot + 1) * in_dim]
                .copy_from_slice(&x[r * in_dim..(r + 1) * in_dim]);
        }
        self.forward_grouped(p, &scratch.x, &scratch.counts, &mut scratch.caches);
        for (b, &count) in scratch.counts.iter().enumerate() {
            for k in 0..count {
                let r = scratch.order[scratch.start[b] + k];
                mean[r * d..(r + 1) * d]
                    .copy_from_slice(&scratch.caches[b].mean[k * d..(k + 1) * d]);
                logvar[r * d..(r + 1) * d]
                    .copy_from_slice(&scratch.caches[b].logvar[k * d..(k + 1) * d]);
            }
        }
    }
}

/// Reusable buffers of [`Ensemble::forward_indexed`].
#[derive(Debug, Clone, Default)]
pub struct IndexedScratch<T> {
    counts: Vec<usize>,
    start: Vec<usize>,
    next: Vec<usize>,
    order: Vec<usize>,
    x: Vec<T>,
    caches: Vec<GaussianCache<T>>,
}
