//! Neural-network core: layers with hand-written backward passes over flat parameter vectors.
//!
//! Every network is a *structure* (shapes and offsets) plus a flat parameter slice `p: &[T]`;
//! gradients are a slice of the same layout. Activations are column-major `features × batch`
//! (each sample's features contiguous). Forward passes fill a cache; backward passes write
//! the gradient slice (they overwrite it: no caller zeroes it first). Everything is generic over [`Scalar`] (`f32` for training,
//! `f64` for the finite-difference tests).
//!
//! ```
//! use rewsac_common::nn::{Activation, Init, Mlp, MlpCache};
//! use rand::SeedableRng;
//! let mlp = Mlp::new(&[3, 16, 2], Activation::Relu, Activation::Identity);
//! let mut p = vec![0.0f32; mlp.num_params()];
//! mlp.init(&mut p, Init::XavierUniform, None, &mut rand::rngs::StdRng::seed_from_u64(1));
//! let mut cache = MlpCache::default();
//! let y = mlp.forward(&p, &[0.1, 0.2, 0.3, 1.0, 0.0, -1.0], 2, &mut cache);
//! assert_eq!(y.len(), 4); // 2 outputs × 2 samples
//! ```

mod activation;
mod ensemble;
pub mod fast_f32;
mod gaussian;
mod gemm;
pub mod gradcheck;
mod gru;
mod init;
mod linear;
mod loss;
mod mlp;
mod optim;
mod params;
mod policy;
mod scalar;
pub mod snapshot;

pub use activation::{Activation, sigmoid};
pub use ensemble::{Ensemble, GaussianCache, GaussianMlp, IndexedScratch};
pub use gaussian::{GaussianHead, softplus};
pub use gemm::{gemm_kernel, with_gemm_threads};
pub use gru::{Gru, GruCache};
pub use init::Init;
pub use linear::{Linear, Through};
pub use loss::{gaussian_nll, mse};
pub use mlp::{Mlp, MlpCache, PredictScratch};
pub use optim::{Adam, AdamConfig, AdamPass, WeightDecay, polyak, sgd_step};
pub use params::{Param, ParamKind, ParamLayout};
pub use policy::{LOG_STD_MAX, LOG_STD_MIN, TanhGaussian};
pub use scalar::{Mat, MatMut, Scalar, gemm, gemm_bias};
