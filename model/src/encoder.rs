//! The fluid encoder with its Z channel (`architectures.py: ResNetEncoder`, test mode).

use burn::prelude::*;

use crate::layers::{ResNetBlock, Resample};
use crate::{Checkpoint, Error, Result};

/// Eight ResNet blocks at full resolution, officially `3 -> 32 -> 32 -> 32 -> 64 -> 64 -> 64 ->
/// 64 -> 65` ([`crate::SlrConfig::encoder_channels`]). The output's last channel is the
/// splatting weight Z, the others are the fluid features F.
#[derive(Module, Debug)]
pub struct FluidEncoder {
    /// The blocks, keys `encoder.gblocks.{i}`.
    pub gblocks: Vec<ResNetBlock>,
}

/// The encoder's output for one image.
#[derive(Clone, Debug)]
pub struct FluidEncoding {
    /// Features F, `[batch, C, H, W]` (C = [`crate::SlrConfig::features`], officially 64).
    pub features: Tensor<4>,
    /// Splatting weight Z, `[batch, 1, H, W]`.
    pub z: Tensor<4>,
}

impl FluidEncoder {
    /// Loads `encoder.gblocks.*` ([`crate::weights::slr::ENCODER`]) with the channel widths
    /// `channels` (input, then each block's output: [`crate::SlrConfig::encoder_channels`]).
    pub fn load(ckpt: &Checkpoint, channels: &[usize; 9], device: &Device) -> Result<Self> {
        let gblocks = ResNetBlock::load_stack(
            ckpt,
            crate::weights::slr::ENCODER,
            channels,
            &[Resample::None; 8],
            device,
        )?;
        Ok(Self { gblocks })
    }

    /// Runs every block and returns each block's output (for parity checks and debugging).
    ///
    /// # Shapes
    /// `[batch, 3, H, W]` (image in [-1, 1]) `-> 8 x [batch, C_i, H, W]`
    pub fn forward_blocks(&self, image: Tensor<4>) -> Result<Vec<Tensor<4>>> {
        let dims = image.dims();
        if dims[1] != 3 {
            return Err(Error::Input {
                what: "image".into(),
                got: dims.to_vec(),
                expected: "[batch, 3, H, W]".into(),
            });
        }
        let mut outs = Vec::with_capacity(self.gblocks.len());
        let mut x = image;
        for block in &self.gblocks {
            x = block.forward(x);
            outs.push(x.clone());
        }
        Ok(outs)
    }

    /// Encodes an image into features and Z.
    ///
    /// # Shapes
    /// `[batch, 3, H, W]` (image in [-1, 1]) `-> features [batch, C, H, W], z [batch, 1, H, W]`
    pub fn forward(&self, image: Tensor<4>) -> Result<FluidEncoding> {
        let out = self.forward_blocks(image)?.pop().expect("eight blocks");
        let c = out.dims()[1] - 1;
        let features = out.clone().narrow(1, 0, c);
        let z = out.narrow(1, c, 1);
        Ok(FluidEncoding { features, z })
    }
}
