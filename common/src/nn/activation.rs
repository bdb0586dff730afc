//! Element-wise activations and their derivatives.
//!
//! | activation | f(z) | f'(z) |
//! |---|---|---|
//! | identity | z | 1 |
//! | ReLU | max(z, 0) | [z > 0] |
//! | SiLU | z·σ(z) | σ(z)·(1 + z·(1 − σ(z))) |
//! | tanh | tanh z | 1 − tanh² z |
//! | sigmoid | σ(z) = 1/(1 + e^{−z}) | σ(z)(1 − σ(z)) |

use super::Real;
use super::fast_f32;
use super::real::{as_f32, as_f32_mut};

/// An element-wise nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `f(z) = z`.
    Identity,
    /// `max(z, 0)`.
    Relu,
    /// `z · σ(z)` (swish).
    Silu,
    /// `tanh z`.
    Tanh,
    /// `σ(z)`.
    Sigmoid,
}

/// The logistic function `1 / (1 + e^{−z})`, stable for large |z| (f32 uses the
/// vectorisable exponential of [`super::fast_f32`]).
#[inline(always)]
pub fn sigmoid<T: Real>(z: T) -> T {
    if z >= T::zero() {
        T::one() / (T::one() + (-z).fast_exp())
    } else {
        let e = z.fast_exp();
        e / (T::one() + e)
    }
}

impl Activation {
    /// `y = f(z)` element-wise.
    pub fn forward<T: Real>(self, z: &[T], y: &mut [T]) {
        debug_assert_eq!(z.len(), y.len());
        if let (Some(z), Some(y)) = (as_f32(z), as_f32_mut(y)) {
            return match self {
                Activation::Identity => y.copy_from_slice(z),
                Activation::Relu => fast_f32::relu_forward(z, y),
                Activation::Silu => fast_f32::silu_forward(z, y),
                Activation::Tanh => fast_f32::tanh_forward(z, y),
                Activation::Sigmoid => fast_f32::sigmoid_forward(z, y),
            };
        }
        y.iter_mut().zip(z).for_each(|(y, &z)| *y = self.value(z));
    }

    /// In place: `d ← d · f'(z)`, given the pre-activation `z` and the output `y = f(z)`.
    pub fn backward<T: Real>(self, z: &[T], y: &[T], d: &mut [T]) {
        debug_assert!(z.len() == d.len() && y.len() == d.len());
        if let (Some(z), Some(y), Some(d)) = (as_f32(z), as_f32(y), as_f32_mut(d)) {
            return match self {
                Activation::Identity => {}
                Activation::Relu => fast_f32::relu_backward(z, d),
                Activation::Silu => fast_f32::silu_backward(z, y, d),
                Activation::Tanh => fast_f32::tanh_backward(y, d),
                Activation::Sigmoid => fast_f32::sigmoid_backward(y, d),
            };
        }
        for ((d, &z), &y) in d.iter_mut().zip(z).zip(y) {
            *d = self.times_slope(*d, z, y);
        }
    }

    /// `f(z)` of one value.
    #[inline(always)]
    pub fn value<T: Real>(self, z: T) -> T {
        match self {
            Activation::Identity => z,
            Activation::Relu => z.max(T::zero()),
            Activation::Silu => z * sigmoid(z),
            Activation::Tanh => z.fast_tanh(),
            Activation::Sigmoid => sigmoid(z),
        }
    }

    /// `d · f'(z)` of one value, given `z` and `y = f(z)`. ReLU selects rather than multiplies,
    /// so a dead unit passes exactly zero whatever `d` is.
    #[inline(always)]
    pub fn times_slope<T: Real>(self, d: T, z: T, y: T) -> T {
        match self {
            Activation::Identity => d,
            Activation::Relu => {
                if z > T::zero() {
                    d
                } else {
                    T::zero()
                }
            }
            Activation::Silu => {
                let s = sigmoid(z);
                d * (s * (T::one() + z * (T::one() - s)))
            }
            Activation::Tanh => d * (T::one() - y * y),
            Activation::Sigmoid => d * (y * (T::one() - y)),
        }
    }
}
