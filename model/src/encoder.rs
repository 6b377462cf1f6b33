//! The fluid encoder with its Z channel (`architectures.py: ResNetEncoder`, test mode).

use burn::prelude::*;

use crate::layers::{ResNetBlock, Resample};
use crate::{Checkpoint, Error, Result};

/// Eight ResNet blocks at full resolution, `3 -> 32 -> 32 -> 32 -> 64 -> 64 -> 64 -> 64 -> 65`.
/// Channels 0..63 of the output are the fluid features F, channel 64 is the splatting weight Z.
#[derive(Module, Debug)]
pub struct FluidEncoder {
    /// The blocks, keys `encoder.gblocks.{i}`.
    pub gblocks: Vec<ResNetBlock>,
}

/// The encoder's output for one image.
#[derive(Clone, Debug)]
pub struct FluidEncoding {
    /// Features F, `[batch, 64, H, W]`.
    pub features: Tensor<4>,
    /// Splatting weight Z, `[batch, 1, H, W]`.
    pub z: Tensor<4>,
}

/// Channel widths of the official encoder.
pub const ENCODER_CHANNELS: [usize; 9] = [3, 32, 32, 32, 64, 64, 64, 64, 65];

impl FluidEncoder {
    /// Loads `encoder.gblocks.*`.
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        let gblocks = ResNetBlock::load_stack(
            ckpt,
            "encoder.gblocks",
            &ENCODER_CHANNELS,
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
    /// `[batch, 3, H, W]` (image in [-1, 1]) `-> features [batch, 64, H, W], z [batch, 1, H, W]`
    pub fn forward(&self, image: Tensor<4>) -> Result<FluidEncoding> {
        let out = self.forward_blocks(image)?.pop().expect("eight blocks");
        let features = out.clone().narrow(1, 0, 64);
        let z = out.narrow(1, 64, 1);
        Ok(FluidEncoding { features, z })
    }
}
