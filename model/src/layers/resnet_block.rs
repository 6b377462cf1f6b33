//! The official pre-activation ResNet block (`blocks.py: ResNet_Block`).

use burn::prelude::*;

use super::{Conv2d, NoiseBn, Resample};
use crate::weights::{join, resnet_block as keys};
use crate::{Checkpoint, Result};

/// `a = Conv3x3(ReLU(BN2(Conv3x3(ReLU(BN1(x))))))` then resample; the skip is `Conv1x1(x)`
/// (with bias) resampled the same way when the block resamples or changes width, the
/// identity otherwise; the output is `a + skip`.
///
/// Keys: `ch_a.0` (BN1), `ch_a.2` (conv), `ch_a.3` (BN2), `ch_a.5` (conv), `ch_b.0` (skip).
#[derive(Module, Debug)]
pub struct ResNetBlock {
    /// BN1 on the input.
    pub bn1: NoiseBn,
    /// First 3x3 convolution, `in -> out`.
    pub conv_a: Conv2d,
    /// BN2.
    pub bn2: NoiseBn,
    /// Second 3x3 convolution, `out -> out`.
    pub conv_b: Conv2d,
    /// The 1x1 skip convolution.
    pub skip: Option<Conv2d>,
    /// Resampling of both paths.
    #[module(skip)]
    pub resample: Resample,
}

impl ResNetBlock {
    /// Loads the block at `prefix` (e.g. `encoder.gblocks.0`).
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        c_in: usize,
        c_out: usize,
        resample: Resample,
        device: &Device,
    ) -> Result<Self> {
        let skip = if resample != Resample::None || c_in != c_out {
            Some(Conv2d::load(
                ckpt,
                &join(&[prefix, keys::SKIP]),
                [c_in, c_out, 1],
                true,
                0,
                device,
            )?)
        } else {
            None
        };
        Ok(Self {
            bn1: NoiseBn::load(ckpt, &join(&[prefix, keys::BN1]), c_in, device)?,
            conv_a: Conv2d::load(
                ckpt,
                &join(&[prefix, keys::CONV_A]),
                [c_in, c_out, 3],
                true,
                1,
                device,
            )?,
            bn2: NoiseBn::load(ckpt, &join(&[prefix, keys::BN2]), c_out, device)?,
            conv_b: Conv2d::load(
                ckpt,
                &join(&[prefix, keys::CONV_B]),
                [c_out, c_out, 3],
                true,
                1,
                device,
            )?,
            skip,
            resample,
        })
    }

    /// Loads the stack `{prefix}.{i}` of `widths.len() - 1` blocks, block i mapping `widths[i]`
    /// to `widths[i + 1]` channels with `resample[i]`.
    pub fn load_stack(
        ckpt: &Checkpoint,
        prefix: &str,
        widths: &[usize],
        resample: &[Resample],
        device: &Device,
    ) -> Result<Vec<Self>> {
        (0..widths.len() - 1)
            .map(|i| {
                Self::load(
                    ckpt,
                    &format!("{prefix}.{i}"),
                    widths[i],
                    widths[i + 1],
                    resample[i],
                    device,
                )
            })
            .collect()
    }

    /// # Shapes
    /// `[batch, in, H, W] -> [batch, out, H', W']` (H' = H, H/2 or 2H by `resample`)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let a = self.conv_a.forward(self.bn1.forward_relu(x.clone()));
        let a = self.conv_b.forward(self.bn2.forward_relu(a));
        let a = self.resample.features(a);
        let b = match &self.skip {
            Some(conv) => self.resample.features(conv.forward(x)),
            None => x,
        };
        a + b
    }
}
