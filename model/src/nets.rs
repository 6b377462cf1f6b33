//! The other SLR sub-networks (`architectures.py`, test mode): the background network, the
//! alpha encoder and the two partial-convolution decoders (the fluid decoder, `projector`, and
//! the alpha refiner, `net_alpha_decoder`).

use burn::prelude::*;

use crate::layers::{PConvBlock, PMask, ResNetBlock, Resample};
use crate::{Checkpoint, Result};

use Resample::{Down as D, None as N, Up as U};

/// Resolution changes of the 8-block "UpDown" layout shared by the background network and both
/// decoders: full, /2, /4, /4, /2, full, full, full.
const UP_DOWN: [Resample; 8] = [N, D, D, N, U, U, N, N];

/// Channel widths of the "UpDown" layout with input `c_in` and output `c_out`.
const fn up_down_widths(c_in: usize, first: usize, c_out: usize) -> [usize; 9] {
    [c_in, first, 128, 256, 256, 128, 128, 128, c_out]
}

/// The background network `net_bg`: 8 ResNet blocks `3 -> 64 -> 128 (/2) -> 256 (/4) -> 256 ->
/// 128 (x2) -> 128 (x2) -> 128 -> 3`; the background layer is `I_b = tanh(output)`.
#[derive(Module, Debug)]
pub struct BackgroundNet {
    /// Keys `net_bg.eblocks.{i}`.
    pub eblocks: Vec<ResNetBlock>,
}

impl BackgroundNet {
    /// Loads `net_bg.eblocks.*`.
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        let eblocks = ResNetBlock::load_stack(
            ckpt,
            "net_bg.eblocks",
            &up_down_widths(3, 64, 3),
            &UP_DOWN,
            device,
        )?;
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

/// The alpha encoder `net_alpha_encoder`: the fluid encoder's layout ending in 2 channels:
/// `L[:, 0]` is the background alpha logit and `L[:, 1]` the fluid alpha logit.
#[derive(Module, Debug)]
pub struct AlphaEncoder {
    /// Keys `net_alpha_encoder.gblocks.{i}`.
    pub gblocks: Vec<ResNetBlock>,
}

impl AlphaEncoder {
    /// Loads `net_alpha_encoder.gblocks.*`.
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        let c = [3, 32, 32, 32, 64, 64, 64, 64, 2];
        let gblocks =
            ResNetBlock::load_stack(ckpt, "net_alpha_encoder.gblocks", &c, &[N; 8], device)?;
        Ok(Self { gblocks })
    }

    /// # Shapes
    /// `[batch, 3, H, W] -> [batch, 2, H, W]` (logits)
    pub fn forward(&self, image: Tensor<4>) -> Tensor<4> {
        self.gblocks.iter().fold(image, |x, b| b.forward(x))
    }
}

/// A partial-convolution decoder: 8 [`PConvBlock`]s in the "UpDown" layout. The first mask is
/// `(input != 0)` per channel; there is no output activation.
#[derive(Module, Debug)]
pub struct PConvDecoder {
    /// Keys `<name>.eblocks.{i}`.
    pub eblocks: Vec<PConvBlock>,
}

impl PConvDecoder {
    /// The fluid decoder `projector`: `64 -> ... -> 3`; `I_f = tanh(output)`.
    pub fn load_fluid_decoder(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        Self::load(ckpt, "projector", up_down_widths(64, 64, 3), device)
    }

    /// The alpha refiner `net_alpha_decoder`: `65 -> ... -> 1`; `alpha_f = sigmoid(output)`.
    pub fn load_alpha_refiner(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        Self::load(ckpt, "net_alpha_decoder", up_down_widths(65, 64, 1), device)
    }

    fn load(ckpt: &Checkpoint, name: &str, c: [usize; 9], device: &Device) -> Result<Self> {
        let eblocks = (0..8)
            .map(|i| {
                PConvBlock::load(
                    ckpt,
                    &format!("{name}.eblocks.{i}"),
                    c[i],
                    c[i + 1],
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
