//! The weight network `w(x_tr; θ_w) ∈ (0, 1)` (docs/design.md §3, the paper's §Weight Prediction
//! Network): a GRU over the depths `h = 0..H−1` of each rollout's standardised feature rows,
//! then linear → sigmoid at every depth, so the weight of `tr_h` reads the features of
//! `tr_0 … tr_h` (model errors accumulate along a rollout).
//!
//! Sets arrive as the flat rows of [`TransitionSets`](crate::algo::imagine::TransitionSets):
//! each names its rollout and depth. A [`SetGrid`] places them on the GRU's step-major grid
//! (step `h`, column `k` for rollout `k`); a rollout that ended early leaves zero inputs in
//! its later cells, whose outputs nothing reads, so they add nothing to any gradient.

use rand::Rng;

use crate::nn::{Gru, GruCache, Init, Linear, ParamLayout, Scalar, sigmoid};

/// The weight network's shape and where its tensors sit in `θ_w`.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightNet {
    gru: Gru,
    head: Linear,
    layout: ParamLayout,
}

/// Why sets cannot be placed on a grid (they would come from a broken rollout or peer).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SetGridError {
    /// `rollout` and `depth` have different lengths.
    #[error("{rollouts} rollout ids but {depths} depths: every set needs one of each")]
    Lengths {
        /// Rollout ids given.
        rollouts: usize,
        /// Depths given.
        depths: usize,
    },
    /// A rollout id or depth is not below the number of sets (a rollout of `n` sets has ids
    /// and depths below `n`).
    #[error("set {set} names rollout {rollout} at depth {depth}, but there are only {sets} sets")]
    OutOfRange {
        /// Index of the set.
        set: usize,
        /// Its rollout id.
        rollout: u32,
        /// Its depth.
        depth: u32,
        /// Sets given.
        sets: usize,
    },
    /// Two sets claim the same rollout and depth.
    #[error("two sets are rollout {rollout} at depth {depth}")]
    Duplicate {
        /// The rollout.
        rollout: u32,
        /// The depth.
        depth: u32,
    },
    /// The feature rows do not fit the sets.
    #[error("{found} feature values for {sets} sets of {dim} features each")]
    Features {
        /// Values given.
        found: usize,
        /// Sets placed.
        sets: usize,
        /// Features per set.
        dim: usize,
    },
    /// A rollout has a set at `depth` but none at `depth − 1`.
    #[error("rollout {rollout} has a set at depth {depth} but none at depth {}", depth - 1)]
    Gap {
        /// The rollout.
        rollout: u32,
        /// The depth after the gap.
        depth: u32,
    },
}

/// Where every set sits on the GRU's step-major grid: `cell[i] = h·R + k`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SetGrid {
    rollouts: usize,
    steps: usize,
    cell: Vec<usize>,
    occupied: Vec<bool>,
}

impl SetGrid {
    /// Places the sets with the given rollout ids and depths (one of each per set); reuses
    /// this grid's buffers.
    ///
    /// # Errors
    /// [`SetGridError`] when the ids and depths do not describe rollouts `0..R`, each with
    /// one set at every depth from 0 to its length.
    pub fn place(&mut self, rollout: &[u32], depth: &[u32]) -> Result<(), SetGridError> {
        let sets = rollout.len();
        if depth.len() != sets {
            return Err(SetGridError::Lengths { rollouts: sets, depths: depth.len() });
        }
        for (set, (&k, &h)) in rollout.iter().zip(depth).enumerate() {
            if k as usize >= sets || h as usize >= sets {
                return Err(SetGridError::OutOfRange { set, rollout: k, depth: h, sets });
            }
        }
        self.rollouts = rollout.iter().map(|&k| k as usize + 1).max().unwrap_or(0);
        self.steps = depth.iter().map(|&h| h as usize + 1).max().unwrap_or(0);
        let r = self.rollouts;
        self.occupied.clear();
        self.occupied.resize(r * self.steps, false);
        self.cell.clear();
        for (&k, &h) in rollout.iter().zip(depth) {
            let cell = h as usize * r + k as usize;
            if std::mem::replace(&mut self.occupied[cell], true) {
                return Err(SetGridError::Duplicate { rollout: k, depth: h });
            }
            self.cell.push(cell);
        }
        for (&k, &h) in rollout.iter().zip(depth) {
            if h > 0 && !self.occupied[(h as usize - 1) * r + k as usize] {
                return Err(SetGridError::Gap { rollout: k, depth: h });
            }
        }
        Ok(())
    }

    /// Number of sets placed.
    pub fn len(&self) -> usize {
        self.cell.len()
    }

    /// Whether no set is placed.
    pub fn is_empty(&self) -> bool {
        self.cell.is_empty()
    }

    /// Grid cells `R · T`.
    fn cells(&self) -> usize {
        self.rollouts * self.steps
    }
}

/// Forward values of one batch of rollouts, for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct WeightCache<T> {
    x: Vec<T>,
    gru: GruCache<T>,
    logits: Vec<T>,
    weights: Vec<T>,
    dy: Vec<T>,
    dh: Vec<T>,
}

impl WeightNet {
    /// A GRU of `hidden` units over `feature_dim`-wide rows, and its linear head.
    pub fn new(feature_dim: usize, hidden: usize) -> Self {
        let mut layout = ParamLayout::new();
        let gru = Gru::new(&mut layout, "gru", 0, feature_dim, hidden);
        let head = Linear::new(&mut layout, "head", 1, hidden, 1);
        Self { gru, head, layout }
    }

    /// Where every tensor sits in `θ_w`.
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// Length of `θ_w`.
    pub fn num_params(&self) -> usize {
        self.layout.len()
    }

    /// Width of a feature row.
    pub fn feature_dim(&self) -> usize {
        self.gru.in_dim
    }

    /// PyTorch's initialisation of the GRU and the head, then the head's bias set to
    /// `last_bias` (3.0: every weight starts near σ(3) ≈ 0.95, docs/design.md §3).
    pub fn init<T: Scalar>(&self, p: &mut [T], last_bias: f64, rng: &mut dyn Rng) {
        self.gru.init(p, rng);
        let h = &self.head;
        let (w, rest) = p[h.w..].split_at_mut(h.in_dim);
        Init::TorchDefault.fill(w, &mut rest[h.b - h.w - h.in_dim..][..1], h.in_dim, 1, rng);
        p[h.b] = T::of(last_bias);
    }

    /// The weights (into `weights`, one per set) of the sets placed on `grid`, from their
    /// standardised feature rows `x` (`feature_dim × sets`, in the sets' order).
    pub fn forward<T: Scalar>(
        &self,
        p: &[T],
        x: &[T],
        grid: &SetGrid,
        cache: &mut WeightCache<T>,
        weights: &mut [T],
    ) {
        let (dim, cells) = (self.feature_dim(), grid.cells());
        cache.x.clear();
        cache.x.resize(dim * cells, T::zero());
        for (i, &cell) in grid.cell.iter().enumerate() {
            cache.x[cell * dim..(cell + 1) * dim].copy_from_slice(&x[i * dim..(i + 1) * dim]);
        }
        self.gru.forward(p, &cache.x, grid.rollouts, grid.steps, &mut cache.gru);
        cache.logits.resize(cells, T::zero());
        self.head.forward(p, cache.gru.hidden_states(), cells, &mut cache.logits);
        cache.weights.clear();
        cache.weights.extend(grid.cell.iter().map(|&cell| sigmoid(cache.logits[cell])));
        weights[..grid.len()].copy_from_slice(&cache.weights);
    }

    /// `∂L/∂θ_w` into `g` from `∂L/∂z_i` of every set's logit `z_i` (`w_i = σ(z_i)`), through
    /// the last [`WeightNet::forward`] on `grid`.
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        grid: &SetGrid,
        cache: &mut WeightCache<T>,
        d_logits: &[T],
        g: &mut [T],
    ) {
        let cells = grid.cells();
        cache.dy.clear();
        cache.dy.resize(cells, T::zero());
        for (&cell, &d) in grid.cell.iter().zip(d_logits) {
            cache.dy[cell] = d;
        }
        cache.dh.resize(self.gru.hidden * cells, T::zero());
        let hidden = cache.gru.hidden_states();
        self.head.backward(p, hidden, &cache.dy, cells, g, Some(&mut cache.dh));
        self.gru.backward(p, &mut cache.gru, &cache.dh, g, None);
    }
}

#[cfg(test)]
mod tests {
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    use super::*;
    use crate::nn::gradcheck::assert_gradient;

    /// Three rollouts of lengths 3, 1 and 2, their sets in the imaginer's depth-major order.
    fn rollouts() -> (Vec<u32>, Vec<u32>) {
        (vec![0, 1, 2, 0, 2, 0], vec![0, 0, 0, 1, 1, 2])
    }

    /// `∂(Σ c_i w_i)/∂θ_w` from the backward pass equals central differences in f64, with
    /// rollouts of unequal length.
    #[test]
    fn gradient_matches_finite_differences() {
        let mut rng = StdRng::seed_from_u64(3);
        let (net, sets) = (WeightNet::new(4, 5), 6);
        let mut p = vec![0.0f64; net.num_params()];
        net.init(&mut p, 0.5, &mut rng);
        let x: Vec<f64> = (0..4 * sets).map(|_| rng.random_range(-1.5..1.5)).collect();
        let c: Vec<f64> = (0..sets).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (rollout, depth) = rollouts();
        let mut grid = SetGrid::default();
        grid.place(&rollout, &depth).map_err(|e| e.to_string()).unwrap();
        let mut cache = WeightCache::default();
        let mut w = vec![0.0; sets];
        let mut loss = |p: &[f64]| {
            let mut cache = WeightCache::default();
            let mut w = vec![0.0; sets];
            net.forward(p, &x, &grid, &mut cache, &mut w);
            w.iter().zip(&c).map(|(w, c)| w * c).sum::<f64>()
        };
        net.forward(&p, &x, &grid, &mut cache, &mut w);
        let d_logits: Vec<f64> = w.iter().zip(&c).map(|(w, c)| c * w * (1.0 - w)).collect();
        let mut g = vec![0.0; net.num_params()];
        net.backward(&p, &grid, &mut cache, &d_logits, &mut g);
        assert_gradient("weight net", &mut loss, &p, &g, 1e-7);
    }

    /// A set's weight depends on its rollout's earlier sets and on nothing else; the initial
    /// weights sit near σ(last bias).
    #[test]
    fn weights_read_only_their_rollout_so_far() {
        let mut rng = StdRng::seed_from_u64(4);
        let net = WeightNet::new(3, 8);
        let mut p = vec![0.0f32; net.num_params()];
        net.init(&mut p, 3.0, &mut rng);
        let (rollout, depth) = rollouts();
        let mut grid = SetGrid::default();
        grid.place(&rollout, &depth).map_err(|e| e.to_string()).unwrap();
        let x: Vec<f32> = (0..18).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (mut cache, mut before, mut after) = (WeightCache::default(), [0.0; 6], [0.0; 6]);
        net.forward(&p, &x, &grid, &mut cache, &mut before);
        assert!(before.iter().all(|&w| (w - sigmoid(3.0f32)).abs() < 0.1), "{before:?}");
        let mut changed = x.clone();
        changed[3 * 3] += 1.0; // set 3: rollout 0, depth 1
        net.forward(&p, &changed, &grid, &mut cache, &mut after);
        for i in 0..6 {
            let reads = rollout[i] == 0 && depth[i] >= 1;
            assert_eq!(before[i] != after[i], reads, "set {i}");
        }
    }

    /// Malformed rollout ids and depths are errors that say what is wrong.
    #[test]
    fn malformed_sets_are_named() {
        let mut grid = SetGrid::default();
        let cases: [(&[u32], &[u32], &str); 4] = [
            (&[0, 0], &[0], "2 rollout ids but 1 depths"),
            (&[0, 7], &[0, 0], "rollout 7 at depth 0, but there are only 2 sets"),
            (&[0, 0], &[1, 1], "two sets are rollout 0 at depth 1"),
            (&[0, 1], &[0, 1], "rollout 1 has a set at depth 1 but none at depth 0"),
        ];
        for (rollout, depth, message) in cases {
            let err = grid.place(rollout, depth).err().map(|e| e.to_string());
            assert!(err.as_deref().is_some_and(|e| e.contains(message)), "{err:?}");
        }
    }
}
