//! The official building blocks (`models/layers/blocks.py`, `normalization.py`). Every block
//! holds the official parameters and buffers and runs in training mode on an autodiff device
//! (batch statistics, noise, power iteration) and in eval mode otherwise (stored statistics,
//! z = 0, stored spectral-norm vectors), as PyTorch's `train()` / `eval()`.

mod conv;
mod interpolate;
mod noise_bn;
mod pconv;
mod pconv_block;
mod plain;
mod resample;
mod resize;
mod resnet_block;
mod spade;

pub use conv::{Conv2d, SpectralNorm};
pub use interpolate::{Interpolation, interpolate};
pub use noise_bn::{NOISE_SIZE, NoiseBn, NoiseLinear};
pub use pconv::{PMask, PartialConv};
pub use pconv_block::PConvBlock;
pub use plain::{Conv, ConvSpec, ConvTranspose, LayerNorm, Linear};
#[cfg(test)]
pub(crate) use resample::bilinear_up2_tensor;
pub use resample::{Resample, avg_pool_down, bilinear_up2, max_pool_down, nearest_up2};
pub use resize::{resize_bilinear, resize_nearest};
pub use resnet_block::ResNetBlock;
pub use spade::{CONDITION_CHANNELS, Spade, condition, instance_norm};
