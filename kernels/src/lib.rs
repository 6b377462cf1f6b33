//! The CPU kernels behind slr's networks on Burn's flex device, on plain row-major `f32`
//! slices (no Burn type here; `model::cpu` is the glue that takes and returns tensors and
//! registers the backward passes with Burn's autodiff).
//!
//! Layered so that imports only run downward:
//! - the ground: [`shape`] (a convolution's geometry), [`scratch`] (per-thread buffers and
//!   outputs written once), [`gemm`] (the matrix product), [`bands`] (how work is cut and
//!   summed in a fixed order), [`padding`] (the zero-padded input read in place);
//! - the convolution algorithms: [`im2col`], [`direct`] (few output channels), [`winograd`] (F(2x2, 3x3), F(4x4, 3x3),
//!   F(2x2, 5x5) and F(4, 5) along one axis over one driver), [`space_to_depth`] (a strided convolution as a stride-1 one),
//!   and the gradients' own paths, [`conv_grad`];
//! - [`dispatch`], which chooses among them for the forward and both gradients;
//! - the other operators: [`pool`], [`resample`] (x2), [`resize`] (any size, by separable
//!   taps), [`motion`] (the motion translator's fused passes), [`splat`] (softmax splatting),
//!   [`batch_norm`], [`instance_norm`], [`correlation`] (RAFT's lookup), [`lpips`], [`linear`], [`layer_norm`],
//!   [`attention`], [`activation`] (GELU, sigmoid, tanh), [`residual`] (residual sums), over
//!   `math`'s vectorisable `exp` and `erf`.
//!
//! Every kernel gives the definition's numbers up to float summation order (each is tested
//! against it); sums are taken in a fixed order, so that a run repeats exactly.

#[macro_use]
mod widest;

mod math;

pub mod bands;
pub mod gemm;
pub mod padding;
pub mod scratch;
pub mod shape;

pub mod conv_grad;
pub mod direct;
pub mod im2col;
pub mod space_to_depth;
pub mod winograd;

pub mod dispatch;

pub mod activation;
pub mod attention;
pub mod batch_norm;
pub mod correlation;
pub mod instance_norm;
pub mod layer_norm;
pub mod linear;
pub mod lpips;
pub mod motion;
pub mod pool;
pub mod resample;
pub mod residual;
pub mod resize;
pub mod splat;

#[cfg(test)]
mod testing;

pub use dispatch::{Algorithm, conv2d, conv2d_bias_grad, conv2d_input_grad, conv2d_weight_grad};
pub use pool::{PoolKind, PoolShape};
pub use shape::ConvShape;
pub use widest::simd;
