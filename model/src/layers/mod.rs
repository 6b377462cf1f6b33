//! The official building blocks (`models/layers/blocks.py`, `normalization.py`), in their
//! test-mode (eval) form: spectral norm folded into the weights, NoiseBN with its stored
//! statistics and z = 0.

mod conv;
mod noise_bn;
mod pconv;
mod pconv_block;
mod resample;
mod resize;
mod resnet_block;
mod spade;

pub use conv::Conv2dFolded;
pub use noise_bn::NoiseBnEval;
pub use pconv::{PMask, PartialConv};
pub use pconv_block::PConvBlock;
pub use resample::{Resample, avg_pool_down, bilinear_up2, max_pool_down, nearest_up2};
pub use resize::{resize_bilinear, resize_nearest};
pub use resnet_block::ResNetBlock;
pub use spade::{Spade, instance_norm};
