//! Flat parameter vectors and their layout.
//!
//! A network's parameters live in one contiguous vector; each tensor is a named range of it
//! (`Param`). Gradients use the same layout, so Adam, Polyak averaging, snapshots and the
//! meta-gradient all work on plain slices, and a snapshot is one slice copy.

use std::ops::Range;

/// Whether a tensor is a weight matrix or a bias (weight decay and initialisation differ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A `rows × cols` matrix (column-major), `rows` outputs by `cols` inputs.
    Weight,
    /// A vector.
    Bias,
    /// Any other learned vector (e.g. the Gaussian head's log-variance bounds).
    Other,
}

/// One named tensor inside a flat parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Name, e.g. `"layer0.weight"`.
    pub name: String,
    /// What it is.
    pub kind: ParamKind,
    /// Shape: `[rows, cols]` for weights, `[len]` otherwise.
    pub shape: Vec<usize>,
    /// Start within the flat vector.
    pub offset: usize,
    /// Layer index (for per-layer weight decay), or `None` for parameters outside layers.
    pub layer: Option<usize>,
}

impl Param {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether it holds no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Its range within the flat vector.
    pub fn range(&self) -> Range<usize> {
        self.offset..self.offset + self.len()
    }
}

/// The layout of a flat parameter vector: tensors in order, back to back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParamLayout {
    params: Vec<Param>,
    len: usize,
}

impl ParamLayout {
    /// An empty layout.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a tensor and returns its offset.
    pub fn push(
        &mut self,
        name: impl Into<String>,
        kind: ParamKind,
        shape: &[usize],
        layer: Option<usize>,
    ) -> usize {
        let offset = self.len;
        let param = Param { name: name.into(), kind, shape: shape.to_vec(), offset, layer };
        self.len += param.len();
        self.params.push(param);
        offset
    }

    /// Appends every tensor of `other` with `prefix` on its name, shifted to the end of this
    /// layout; returns the shift (the offset of `other`'s first value here).
    pub fn append(&mut self, prefix: &str, other: &ParamLayout) -> usize {
        let base = self.len;
        for p in &other.params {
            let mut p = p.clone();
            p.name = format!("{prefix}{}", p.name);
            p.offset += base;
            self.params.push(p);
        }
        self.len += other.len;
        base
    }

    /// Total number of values.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the layout holds no values.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The tensors in order.
    pub fn params(&self) -> &[Param] {
        &self.params
    }

    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| p.name == name)
    }
}
