//! Depth Anything (V1 and V2): monocular relative inverse depth for the surface simulation's
//! mesh, as transformers' `DepthAnythingForDepthEstimation` (DINOv2 backbone, DPT neck, depth
//! head) from a model folder (`config.json` + `model.safetensors`) under the file's own keys.
//!
//! [`DepthAnything::forward`] is the network on prepared pixels; [`DepthAnything::predict`]
//! adds the processor's resize and normalisation and the bicubic resize back to the photo.

mod config;
mod dinov2;
mod dpt;
mod preprocess;

use std::path::Path;

use burn::prelude::*;

pub use config::{DepthAnythingConfig, Dinov2Config};
pub use dinov2::Dinov2;
pub use dpt::{Head, Neck};
pub use preprocess::{IMAGENET_MEAN, IMAGENET_STD, normalise, resize_output_size, resize_rgb8};

use crate::layers::{Interpolation, interpolate};
use crate::{Checkpoint, Error, Result, tensor_from_vec, tensor_to_vec};

/// The processor's default target size (the released models' `preprocessor_config.json`).
pub const DEFAULT_SIZE: usize = 518;

/// `DepthAnythingForDepthEstimation` in eval mode.
#[derive(Module, Debug)]
pub struct DepthAnything {
    /// The ViT.
    pub backbone: Dinov2,
    /// Reassemble and fusion.
    pub neck: Neck,
    /// Depth head.
    pub head: Head,
    #[module(skip)]
    patch: usize,
}

/// What [`DepthAnything::forward`] computed, for checks against the reference.
#[derive(Debug)]
pub struct DepthIntermediates {
    /// The backbone's selected hidden states, `[B, 1 + h w, C]` each.
    pub backbone: Vec<Tensor<3>>,
    /// The neck's fused maps, coarsest first.
    pub neck: Vec<Tensor<4>>,
    /// The prediction, `[B, H, W]`.
    pub depth: Tensor<3>,
}

impl DepthAnything {
    /// Loads a model folder: `dir/config.json` and `dir/model.safetensors`.
    pub fn open(dir: &Path, device: &Device) -> Result<Self> {
        if !dir.is_dir() {
            return Err(Error::Config {
                path: dir.into(),
                reason: "not a folder (a Depth Anything model folder holds config.json and model.safetensors)".into(),
            });
        }
        let config_path = dir.join("config.json");
        if !config_path.is_file() {
            return Err(Error::Config {
                path: config_path,
                reason: "no such file (a Depth Anything model folder holds config.json and model.safetensors)".into(),
            });
        }
        let config = DepthAnythingConfig::open(&config_path)?;
        let ckpt = Checkpoint::open(&dir.join("model.safetensors"))?;
        let model = Self::load(&ckpt, &config, device)?;
        ckpt.warn_unused("Depth Anything");
        Ok(model)
    }

    /// Builds the network for `config` from `ckpt`'s tensors.
    pub fn load(ckpt: &Checkpoint, config: &DepthAnythingConfig, device: &Device) -> Result<Self> {
        Ok(Self {
            backbone: Dinov2::load(ckpt, &config.backbone, config.mlp_hidden(), device)?,
            neck: Neck::load(ckpt, config, device)?,
            head: Head::load(ckpt, config, device)?,
            patch: config.patch_size,
        })
    }

    /// The patch side, pixels.
    pub fn patch_size(&self) -> usize {
        self.patch
    }

    /// The prediction for prepared pixels (relative inverse depth: larger = nearer).
    ///
    /// # Shapes
    /// `[B, 3, H, W] -> [B, (H / p) p, (W / p) p]`
    pub fn forward(&self, pixels: Tensor<4>) -> Tensor<3> {
        self.forward_all(pixels).depth
    }

    /// [`Self::forward`] with the backbone's and the neck's outputs.
    pub fn forward_all(&self, pixels: Tensor<4>) -> DepthIntermediates {
        let [_, _, height, width] = pixels.dims();
        let (h, w) = (height / self.patch, width / self.patch);
        let backbone = self.backbone.forward(pixels);
        let neck = self.neck.forward(backbone.clone(), [h, w]);
        let depth = self
            .head
            .forward(neck.clone(), [h * self.patch, w * self.patch]);
        DepthIntermediates {
            backbone,
            neck,
            depth,
        }
    }

    /// Relative inverse depth of an 8-bit RGB photo (`[height, width, 3]`, row-major) at the
    /// photo's size: resized so the side closer to `size` becomes a multiple of the patch
    /// (aspect kept), normalised, run, and resized back bicubically.
    ///
    /// # Shapes
    /// `-> [height, width]` (row-major)
    pub fn predict(
        &self,
        rgb: &[u8],
        [height, width]: [usize; 2],
        size: usize,
        device: &Device,
    ) -> Result<Vec<f32>> {
        let too_small = || Error::Input {
            what: "the photo".into(),
            got: vec![height, width],
            expected: format!(
                "a photo that is at least one {0}x{0} patch at size {size}",
                self.patch
            ),
        };
        if rgb.len() != height * width * 3 || height == 0 || width == 0 {
            return Err(Error::Input {
                what: "the photo".into(),
                got: vec![rgb.len()],
                expected: format!("{height} x {width} x 3 bytes"),
            });
        }
        let [h, w] = resize_output_size([height, width], size, self.patch).ok_or_else(too_small)?;
        let resized = resize_rgb8(rgb, [height, width], [h, w]);
        let pixels = tensor_from_vec(normalise(&resized, [h, w]), [1, 3, h, w], device);
        let depth = self.forward(pixels);
        let [_, dh, dw] = depth.dims();
        let depth = interpolate(
            depth.reshape([1, 1, dh, dw]),
            [height, width],
            Interpolation::Bicubic,
        );
        Ok(tensor_to_vec(depth))
    }
}
