//! Multi-channel partial convolution (`partialconv2d.py: PartialConv2d`, `multi_channel=True`,
//! `return_mask=True`) and its mask.

use burn::prelude::*;

use super::Conv2d;
use crate::{Checkpoint, Result};

/// A partial-convolution mask. The first mask of a decoder is per channel (`[B, C, H, W]`);
/// after a partial convolution it is the same on every output channel, kept as `[B, 1, H, W]`
/// with the channel count it stands for.
#[derive(Clone, Debug)]
pub struct PMask {
    /// `[B, C, H, W]` or `[B, 1, H, W]` (uniform over `channels`), values in {0, 1}.
    pub mask: Tensor<4>,
    /// The number of channels the mask covers.
    pub channels: usize,
}

impl PMask {
    /// The mask `(x != 0)` per channel, as the official decoders start.
    pub fn nonzero(x: &Tensor<4>) -> Self {
        let channels = x.dims()[1];
        Self {
            mask: x.clone().not_equal_elem(0.0).float(),
            channels,
        }
    }

    /// `sum_c m_c`, `[B, 1, H, W]`.
    fn channel_sum(&self) -> Tensor<4> {
        if self.mask.dims()[1] == 1 {
            self.mask.clone() * self.channels as f32
        } else {
            self.mask.clone().sum_dim(1)
        }
    }

    /// The mask resampled with `f` (max pooling or nearest for the official blocks).
    pub fn map(&self, f: impl Fn(Tensor<4>) -> Tensor<4>) -> Self {
        Self {
            mask: f(self.mask.clone()),
            channels: self.channels,
        }
    }
}

/// `PartialConv2d` 3x3, padding 1, bias, spectral norm folded.
///
/// `s = conv(m, ones)` is the 3x3 box sum of the channel-summed mask (a box filter, not a
/// convolution with a ones kernel: same numbers, a fraction of the work);
/// `out = (conv(x m, W) * 9 C_in / (s + 1e-8) * clamp(s, 0, 1) + b) * clamp(s, 0, 1)` and the
/// new mask is `clamp(s, 0, 1)` on all output channels.
#[derive(Module, Debug)]
pub struct PartialConv {
    /// The convolution (bias applied separately).
    pub conv: Conv2d,
}

impl PartialConv {
    /// Loads `prefix.weight_orig/_u/_v` and `prefix.bias`.
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        c_in: usize,
        c_out: usize,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            conv: Conv2d::load(ckpt, prefix, [c_in, c_out, 3], true, 1, device)?,
        })
    }

    /// # Shapes
    /// `x [B, in, H, W]`, mask over `in` channels `-> ([B, out, H, W], mask [B, 1, H, W] over out)`
    pub fn forward(&self, x: Tensor<4>, mask: &PMask) -> (Tensor<4>, PMask) {
        let c_in = mask.channels as f32;
        let s = crate::cpu::avg_pool2d(mask.channel_sum(), 3, 1, 1) * 9.0;
        let update = s.clone().clamp(0.0, 1.0);
        let ratio = (s + 1e-8).recip() * (9.0 * c_in) * update.clone();
        let raw = crate::cpu::conv2d(
            x * mask.mask.clone(),
            self.conv.effective_weight(),
            None,
            burn::tensor::ops::ConvOptions::new([1, 1], [1, 1], [1, 1], 1),
        );
        let c_out = self.conv.weight.dims()[0];
        let bias = self
            .conv
            .bias
            .as_ref()
            .expect("partial convolutions have a bias")
            .val();
        let out = crate::cpu::partial_rescale(raw, ratio, bias, update.clone());
        (
            out,
            PMask {
                mask: update,
                channels: c_out,
            },
        )
    }
}
