//! The other SLR sub-networks (`architectures.py`, test mode): the background network, the
//! alpha encoder and the two partial-convolution decoders (the fluid decoder, `projector`, and
//! the alpha refiner, `net_alpha_decoder`).

use burn::prelude::*;

use crate::layers::{PConvBlock, PMask, ResNetBlock, Resample};
use crate::{Checkpoint, Result, weights};

use Resample::{Down as D, None as N, Up as U};

/// Resolution changes of the 8-block "UpDown" layout shared by the background network and both
/// decoders: full, /2, /4, /4, /2, full, full, full.
const UP_DOWN: [Resample; 8] = [N, D, D, N, U, U, N, N];

/// The background network `net_bg`: 8 ResNet blocks in the "UpDown" layout, officially `3 -> 64
/// -> 128 (/2) -> 256 (/4) -> 256 -> 128 (x2) -> 128 (x2) -> 128 -> 3`
/// ([`crate::SlrConfig::background_channels`]); the background layer is `I_b = tanh(output)`.
#[derive(Module, Debug)]
pub struct BackgroundNet {
    /// Keys `net_bg.eblocks.{i}`.
    pub eblocks: Vec<ResNetBlock>,
}

impl BackgroundNet {
    /// Loads `net_bg.eblocks.*` ([`weights::slr::BACKGROUND`]) with the channel widths
    /// `channels` (input, then each block's output).
    pub fn load(ckpt: &Checkpoint, channels: &[usize; 9], device: &Device) -> Result<Self> {
        let eblocks =
            ResNetBlock::load_stack(ckpt, weights::slr::BACKGROUND, channels, &UP_DOWN, device)?;
        Ok(Self { eblocks })
    }

    /// The raw output (before tanh).
    ///
    /// # Shapes
    /// `[batch, 3, H, W] -> [batch, 3, H, W]` (H, W divisible by 4)
    pub fn forward(&self, image: Tensor<4>) -> Tensor<4> {
        self.eblocks.iter().fold(image, |x, b| b.forward(x))
    }
}

/// The alpha encoder `net_alpha_encoder`: the fluid encoder's layout ending in 2 channels
/// ([`crate::SlrConfig::alpha_encoder_channels`]): `L[:, 0]` is the background alpha logit and
/// `L[:, 1]` the fluid alpha logit.
#[derive(Module, Debug)]
pub struct AlphaEncoder {
    /// Keys `net_alpha_encoder.gblocks.{i}`.
    pub gblocks: Vec<ResNetBlock>,
}

impl AlphaEncoder {
    /// Loads `net_alpha_encoder.gblocks.*` ([`weights::slr::ALPHA_ENCODER`]) with the channel
    /// widths `channels`.
    pub fn load(ckpt: &Checkpoint, channels: &[usize; 9], device: &Device) -> Result<Self> {
        let gblocks =
            ResNetBlock::load_stack(ckpt, weights::slr::ALPHA_ENCODER, channels, &[N; 8], device)?;
        Ok(Self { gblocks })
    }

    /// # Shapes
    /// `[batch, 3, H, W] -> [batch, 2, H, W]` (logits)
    pub fn forward(&self, image: Tensor<4>) -> Tensor<4> {
        self.gblocks.iter().fold(image, |x, b| b.forward(x))
    }
}

/// A partial-convolution decoder: 8 [`PConvBlock`]s in the "UpDown" layout. The first mask is
/// `(input != 0)` per channel; there is no output activation. Two of them in SLR: the fluid
/// decoder `projector` (`C -> ... -> 3`, `I_f = tanh(output)`,
/// [`crate::SlrConfig::fluid_decoder_channels`]) and the alpha refiner `net_alpha_decoder`
/// (`C + 1 -> ... -> 1`, `alpha_f = sigmoid(output)`,
/// [`crate::SlrConfig::alpha_refiner_channels`]).
#[derive(Module, Debug)]
pub struct PConvDecoder {
    /// Keys `<name>.eblocks.{i}`.
    pub eblocks: Vec<PConvBlock>,
}

impl PConvDecoder {
    /// Loads the decoder whose blocks are at `prefix.{i}` (e.g.
    /// [`weights::slr::FLUID_DECODER`]) with the channel widths `channels` (input, then each
    /// block's output).
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        channels: &[usize; 9],
        device: &Device,
    ) -> Result<Self> {
        let eblocks = (0..8)
            .map(|i| {
                PConvBlock::load(
                    ckpt,
                    &weights::join(&[prefix, &i.to_string()]),
                    channels[i],
                    channels[i + 1],
                    UP_DOWN[i],
                    device,
                )
            })
            .collect::<Result<_>>()?;
        Ok(Self { eblocks })
    }

    /// Runs every block and returns each block's output.
    ///
    /// # Shapes
    /// `[batch, C_in, H, W] -> 8 x [batch, C_i, H_i, W_i]`
    pub fn forward_blocks(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let mut mask = PMask::nonzero(&x);
        let mut x = x;
        let mut outs = Vec::with_capacity(self.eblocks.len());
        for b in &self.eblocks {
            (x, mask) = b.forward(x, &mask);
            outs.push(x.clone());
        }
        outs
    }

    /// # Shapes
    /// `[batch, C_in, H, W] -> [batch, C_out, H, W]` (raw, no activation)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.forward_blocks(x).pop().expect("eight blocks")
    }
}
