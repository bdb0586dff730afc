//! Seeded initialisation schemes.

use rand::{Rng, RngExt};

use super::Scalar;

/// How weight matrices are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Glorot/Xavier uniform: `U(±√(6 / (fan_in + fan_out)))`.
    XavierUniform,
    /// He/Kaiming uniform for ReLU: `U(±√(6 / fan_in))`.
    HeUniform,
    /// PyTorch's `nn.Linear` default: `U(±1/√fan_in)` for weights and biases.
    TorchDefault,
}

impl Init {
    /// Half-width of the uniform distribution of the weights.
    pub fn weight_bound(self, fan_in: usize, fan_out: usize) -> f64 {
        match self {
            Init::XavierUniform => (6.0 / (fan_in + fan_out) as f64).sqrt(),
            Init::HeUniform => (6.0 / fan_in as f64).sqrt(),
            Init::TorchDefault => 1.0 / (fan_in as f64).sqrt(),
        }
    }

    /// Fills a `fan_out × fan_in` weight matrix and its bias; biases are zero except for
    /// [`Init::TorchDefault`].
    pub fn fill<T: Scalar>(
        self,
        w: &mut [T],
        b: &mut [T],
        fan_in: usize,
        fan_out: usize,
        rng: &mut dyn Rng,
    ) {
        let bound = self.weight_bound(fan_in, fan_out);
        for x in w.iter_mut() {
            *x = T::of(rng.random_range(-bound..bound));
        }
        let bias_bound = 1.0 / (fan_in as f64).sqrt();
        for x in b.iter_mut() {
            *x = match self {
                Init::TorchDefault => T::of(rng.random_range(-bias_bound..bias_bound)),
                _ => T::zero(),
            };
        }
    }
}
