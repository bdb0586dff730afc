//! Element-wise activations and their derivatives.
//!
//! | activation | f(z) | f'(z) |
//! |---|---|---|
//! | identity | z | 1 |
//! | ReLU | max(z, 0) | 1 if z > 0, else 0 |
//! | SiLU | z·σ(z) | σ(z)·(1 + z·(1 − σ(z))) |
//! | tanh | tanh z | 1 − tanh² z |
//! | sigmoid | σ(z) = 1/(1 + e^{−z}) | σ(z)(1 − σ(z)) |

use super::Scalar;
use super::fast_f32;
use super::scalar::{as_f32, as_f32_mut};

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
pub fn sigmoid<T: Scalar>(z: T) -> T {
    if z >= T::zero() {
        T::one() / (T::one() + (-z).fast_exp())
    } else {
        let e = z.fast_exp();
        e / (T::one() + e)
    }
}

impl Activation {
    /// `y = f(z)` element-wise.
    pub fn forward<T: Scalar>(self, z: &[T], y: &mut [T]) {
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

    /// Whether the backward pass needs `f'(z)` kept from the forward pass: for every
    /// activation but SiLU the slope is a function of the output `y = f(z)` alone, so the
    /// forward pass keeps `y` and nothing else.
    pub fn needs_slope(self) -> bool {
        matches!(self, Activation::Silu)
    }

    /// In place: `d ← d · f'(z)`, given the output `y = f(z)` and, for an activation that
    /// [needs it](Self::needs_slope), the slope `s = f'(z)` from the forward pass (otherwise
    /// `s` is not read and may be empty).
    pub fn backward<T: Scalar>(self, y: &[T], s: &[T], d: &mut [T]) {
        debug_assert!(y.len() == d.len() && (!self.needs_slope() || s.len() == d.len()));
        if let (Some(y), Some(s), Some(d)) = (as_f32(y), as_f32(s), as_f32_mut(d)) {
            return match self {
                Activation::Identity => {}
                Activation::Relu => fast_f32::relu_backward(y, d),
                Activation::Silu => fast_f32::times_cached_slope(s, d),
                Activation::Tanh => fast_f32::tanh_backward(y, d),
                Activation::Sigmoid => fast_f32::sigmoid_backward(y, d),
            };
        }
        if self.needs_slope() {
            d.iter_mut().zip(s).for_each(|(d, &s)| *d *= s);
        } else {
            d.iter_mut().zip(y).for_each(|(d, &y)| *d = self.times_slope(*d, y, T::zero()));
        }
    }

    /// `f(z)` of one value.
    #[inline(always)]
    pub fn value<T: Scalar>(self, z: T) -> T {
        match self {
            Activation::Identity => z,
            Activation::Relu => z.max(T::zero()),
            Activation::Silu => z * sigmoid(z),
            Activation::Tanh => z.fast_tanh(),
            Activation::Sigmoid => sigmoid(z),
        }
    }

    /// `(f(z), f'(z))` of one value: what the forward pass keeps for an activation that
    /// [needs its slope](Self::needs_slope). SiLU's slope `σ(1 + z(1 − σ))` is `σ + y(1 − σ)`.
    #[inline(always)]
    pub fn value_and_slope<T: Scalar>(self, z: T) -> (T, T) {
        match self {
            Activation::Silu => {
                let s = sigmoid(z);
                let y = z * s;
                (y, s + y * (T::one() - s))
            }
            f => {
                let y = f.value(z);
                (y, f.times_slope(T::one(), y, T::zero()))
            }
        }
    }

    /// `d · f'(z)` of one value, given `y = f(z)` and the kept slope `s` (read by SiLU only).
    /// ReLU selects rather than multiplies, so a dead unit passes exactly zero whatever `d` is
    /// (`y > 0` exactly when `z > 0`).
    #[inline(always)]
    pub fn times_slope<T: Scalar>(self, d: T, y: T, s: T) -> T {
        match self {
            Activation::Identity => d,
            Activation::Relu => {
                if y > T::zero() {
                    d
                } else {
                    T::zero()
                }
            }
            Activation::Silu => d * s,
            Activation::Tanh => d * (T::one() - y * y),
            Activation::Sigmoid => d * (y * (T::one() - y)),
        }
    }
}
