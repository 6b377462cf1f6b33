//! The partial-convolution ResNet block of the decoders (`blocks.py: ResNet_Block_Pconv2`).

use burn::prelude::*;

use super::pconv::{PMask, PartialConv};
use super::{Conv2d, NoiseBn, Resample};
use crate::weights::{conv, join, pconv_block as keys};
use crate::{Checkpoint, Result};

/// `(x1, m) = PBN1(x, m)`, ReLU, `(x2, m2) = PConv(x1, m)`, PBN2, ReLU,
/// `(x3, m3) = PConv(x2, m2)`; x3 and the skip `Conv1x1(x)` (no bias) are resampled with average
/// pooling / bilinear, the mask with max pooling / nearest; returns `(x3 + skip, m3)`. The skip
/// is the identity when the block neither resamples nor changes width. Partial batch norm takes
/// its training statistics over the mask ([`NoiseBn::forward_masked`]); in eval it is the batch
/// norm with stored statistics on all of x, mask unchanged.
///
/// Keys: `bn_noise1.pbn`, `conv_aa`, `bn_noise2.pbn`, `conv_ab`, `conv_b`.
#[derive(Module, Debug)]
pub struct PConvBlock {
    /// PBN1.
    pub bn1: NoiseBn,
    /// First partial convolution.
    pub conv_a: PartialConv,
    /// PBN2.
    pub bn2: NoiseBn,
    /// Second partial convolution.
    pub conv_b: PartialConv,
    /// The 1x1 skip convolution (no bias), when used.
    pub skip: Option<Conv2d>,
    /// The skip convolution the official block builds but never uses (identity skip): kept so
    /// that parameter counts and exported checkpoints are the official ones.
    pub idle_skip: Option<Conv2d>,
    /// Resampling.
    #[module(skip)]
    pub resample: Resample,
}

impl PConvBlock {
    /// Loads the block at `prefix` (e.g. `projector.eblocks.0`).
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        c_in: usize,
        c_out: usize,
        resample: Resample,
        device: &Device,
    ) -> Result<Self> {
        let skip_key = join(&[prefix, keys::SKIP]);
        let conv = || Conv2d::load(ckpt, &skip_key, [c_in, c_out, 1], false, 0, device);
        let (skip, idle_skip) = if resample != Resample::None || c_in != c_out {
            (Some(conv()?), None)
        } else if ckpt.provides(&join(&[&skip_key, conv::WEIGHT_ORIG])) {
            (None, Some(conv()?))
        } else {
            (None, None)
        };
        Ok(Self {
            bn1: NoiseBn::load_partial(ckpt, &join(&[prefix, keys::BN1]), c_in, device)?,
            conv_a: PartialConv::load(ckpt, &join(&[prefix, keys::CONV_A]), c_in, c_out, device)?,
            bn2: NoiseBn::load_partial(ckpt, &join(&[prefix, keys::BN2]), c_out, device)?,
            conv_b: PartialConv::load(ckpt, &join(&[prefix, keys::CONV_B]), c_out, c_out, device)?,
            skip,
            idle_skip,
            resample,
        })
    }

    /// # Shapes
    /// `x [B, in, H, W]` with its mask `-> ([B, out, H', W'], mask)`
    pub fn forward(&self, x: Tensor<4>, mask: &PMask) -> (Tensor<4>, PMask) {
        let a = self.bn1.forward_masked_relu(x.clone(), Some(&mask.mask));
        let (a, m) = self.conv_a.forward(a, mask);
        let a = self.bn2.forward_masked_relu(a, Some(&m.mask));
        let (a, m) = self.conv_b.forward(a, &m);
        let r = self.resample;
        let a = r.features(a);
        let m = m.map(|t| r.mask(t));
        let b = match &self.skip {
            Some(conv) => r.features(conv.forward(x)),
            None => x,
        };
        (a + b, m)
    }
}
