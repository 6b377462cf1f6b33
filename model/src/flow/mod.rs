//! RAFT optical flow (Teed and Deng, ECCV 2020) as torchvision's `raft_large`: feature and
//! context encoders, the all-pairs correlation pyramid (4 levels, radius 4), the ConvGRU
//! update block and the learned convex upsampling, from torchvision's `.pth` state dict
//! (`Raft_Large_Weights`) under its own keys. The flow is forward (first frame -> second),
//! in pixels, channel 0 = u (x), 1 = v (y).
//!
//! [`Raft::forward`] is the network on prepared frames (`[-1, 1]`, sides multiples of 8);
//! [`Raft::predict`] takes 8-bit frames of any size, pads them to a multiple of 8 by
//! replicating the border (split evenly between the sides, as the original `InputPadder`)
//! and crops the flow back.

mod corr;
mod encoder;
mod update;

use std::path::Path;

use burn::prelude::*;

pub use corr::CorrPyramid;
pub use encoder::{FeatureEncoder, NormKind};
pub use update::{UpdateBlock, UpdateContext, upsample_convex};

use crate::{Checkpoint, Error, Result, tensor_from_vec, tensor_to_vec};

/// torchvision's default number of flow updates.
pub const DEFAULT_ITERS: usize = 12;
/// Correlation pyramid levels of `raft_large`.
pub const CORR_LEVELS: usize = 4;
/// Correlation lookup radius of `raft_large`.
pub const CORR_RADIUS: usize = 4;
/// The smallest side RAFT takes (after padding): the coarsest correlation level must keep
/// one pixel.
pub const MIN_SIDE: usize = 8 << (CORR_LEVELS - 1);

/// The largest correlation pyramid [`Raft::predict`] builds, bytes (1920x1080 frames need
/// 5.6 GB).
pub const MAX_CORRELATION_BYTES: f64 = 8e9;

/// `raft_large` in eval mode.
#[derive(Module, Debug)]
pub struct Raft {
    /// Instance-normalised feature encoder.
    pub feature_encoder: FeatureEncoder,
    /// Batch-normalised context encoder.
    pub context_encoder: FeatureEncoder,
    /// Update block and mask predictor.
    pub update: UpdateBlock,
}

impl Raft {
    /// Loads torchvision's `raft_large` state dict (`.pth`, or a `.safetensors` with the same
    /// keys).
    pub fn open(path: &Path, device: &Device) -> Result<Self> {
        let ckpt = Checkpoint::open(path)?;
        let model = Self::load(&ckpt, device)?;
        ckpt.warn_unused("RAFT");
        Ok(model)
    }

    /// Builds the network from `ckpt`.
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        let corr_channels = CORR_LEVELS * (2 * CORR_RADIUS + 1).pow(2);
        let context = encoder::LAYERS[4] - update::HIDDEN;
        Ok(Self {
            feature_encoder: FeatureEncoder::load(
                ckpt,
                "feature_encoder",
                NormKind::Instance,
                device,
            )?,
            context_encoder: FeatureEncoder::load(
                ckpt,
                "context_encoder",
                NormKind::Batch,
                device,
            )?,
            update: UpdateBlock::load(ckpt, corr_channels, context, device)?,
        })
    }

    /// The encoders' outputs: both frames' features and the first frame's context (before
    /// its split into hidden state and context).
    ///
    /// # Shapes
    /// `[B, 3, H, W] x 2 -> 3 x [B, 256, H / 8, W / 8]`
    pub fn encode(
        &self,
        image1: Tensor<4>,
        image2: Tensor<4>,
    ) -> (Tensor<4>, Tensor<4>, Tensor<4>) {
        let b = image1.dims()[0];
        let fmaps = self
            .feature_encoder
            .forward(Tensor::cat(vec![image1.clone(), image2], 0));
        let fmap1 = fmaps.clone().narrow(0, 0, b);
        let fmap2 = fmaps.narrow(0, b, b);
        (fmap1, fmap2, self.context_encoder.forward(image1))
    }

    /// The flow after each of `iters` updates, upsampled (what torchvision's forward returns).
    ///
    /// # Shapes
    /// `image1, image2 [B, 3, H, W]` in `[-1, 1]`, `H, W` multiples of 8
    /// `-> iters x [B, 2, H, W]`
    pub fn forward(&self, image1: Tensor<4>, image2: Tensor<4>, iters: usize) -> Vec<Tensor<4>> {
        self.run(image1, image2, iters, true)
    }

    /// The flow after `iters` updates: the last of [`Self::forward`]'s list, with the mask
    /// predictor and the upsampling run once instead of at every update.
    ///
    /// # Shapes
    /// As [`Self::forward`], `-> [B, 2, H, W]`
    pub fn flow(&self, image1: Tensor<4>, image2: Tensor<4>, iters: usize) -> Tensor<4> {
        self.run(image1, image2, iters.max(1), false)
            .pop()
            .expect("at least one update")
    }

    /// The updates; every one upsampled when `all`, else only the last.
    fn run(&self, image1: Tensor<4>, image2: Tensor<4>, iters: usize, all: bool) -> Vec<Tensor<4>> {
        let device = image1.device();
        let (fmap1, fmap2, context) = self.encode(image1, image2);
        let [b, _, h, w] = fmap1.dims();
        let pyramid = CorrPyramid::new(fmap1, fmap2, CORR_LEVELS, CORR_RADIUS);
        let c = context.dims()[1];
        let mut hidden = crate::cpu::tanh(context.clone().narrow(1, 0, update::HIDDEN));
        let context = self
            .update
            .context(burn::tensor::activation::relu(context.narrow(
                1,
                update::HIDDEN,
                c - update::HIDDEN,
            )));
        let coords0 = coords_grid(b, h, w, &device);
        let mut coords1 = coords0.clone();
        let mut out = Vec::with_capacity(if all { iters } else { 1 });
        for i in 0..iters {
            let corr = pyramid.lookup(coords1.clone());
            let flow = coords1.clone() - coords0.clone();
            let (next, delta) = self.update.forward(hidden, &context, corr, flow);
            hidden = next;
            coords1 = coords1 + delta;
            if all || i + 1 == iters {
                let mask = self.update.mask(hidden.clone());
                out.push(upsample_convex(coords1.clone() - coords0.clone(), mask));
            }
        }
        out
    }

    /// The forward flow from the first 8-bit RGB frame to the second (`[height, width, 3]`,
    /// row-major, the same size) after `iters` updates, at the frames' size.
    ///
    /// # Shapes
    /// `-> [2, height, width]` (row-major; u then v, pixels)
    pub fn predict(
        &self,
        frame1: &[u8],
        frame2: &[u8],
        [height, width]: [usize; 2],
        iters: usize,
        device: &Device,
    ) -> Result<Vec<f32>> {
        for (what, f) in [("the first frame", frame1), ("the second frame", frame2)] {
            if f.len() != height * width * 3 {
                return Err(Error::Input {
                    what: what.into(),
                    got: vec![f.len()],
                    expected: format!("{height} x {width} x 3 bytes"),
                });
            }
        }
        if iters == 0 {
            return Err(Error::Input {
                what: "the number of flow updates".into(),
                got: vec![0],
                expected: "at least 1".into(),
            });
        }
        let (ph, pw) = (height.div_ceil(8) * 8, width.div_ceil(8) * 8);
        if ph.min(pw) < MIN_SIDE {
            return Err(Error::Input {
                what: "the frames".into(),
                got: vec![height, width],
                expected: format!("frames at least {MIN_SIDE} pixels on each side"),
            });
        }
        // The correlation pyramid holds (h w / 64)^2 values, and a third more for its
        // coarser levels: refuse what cannot fit rather than abort on allocation.
        let cells = (ph / 8) as f64 * (pw / 8) as f64;
        let bytes = cells * cells * 4.0 * (4.0 / 3.0);
        if bytes > MAX_CORRELATION_BYTES {
            return Err(Error::Input {
                what: "the frames".into(),
                got: vec![height, width],
                expected: format!(
                    "frames whose correlation volume fits in {:.0} GB (this size needs {:.1} GB: resize the frames)",
                    MAX_CORRELATION_BYTES / 1e9,
                    bytes / 1e9
                ),
            });
        }
        let (top, left) = ((ph - height) / 2, (pw - width) / 2);
        let prepare = |rgb: &[u8]| {
            let mut planar = vec![0f32; 3 * ph * pw];
            for y in 0..ph {
                let sy = y.saturating_sub(top).min(height - 1);
                for x in 0..pw {
                    let sx = x.saturating_sub(left).min(width - 1);
                    for c in 0..3 {
                        let v = f32::from(rgb[(sy * width + sx) * 3 + c]);
                        planar[(c * ph + y) * pw + x] = v / 127.5 - 1.0;
                    }
                }
            }
            tensor_from_vec(planar, [1, 3, ph, pw], device)
        };
        let flow = self.flow(prepare(frame1), prepare(frame2), iters);
        let flow = flow.slice([0..1, 0..2, top..top + height, left..left + width]);
        Ok(tensor_to_vec(flow))
    }
}

/// Each pixel's own coordinates: channel 0 x, channel 1 y.
///
/// # Shapes
/// `-> [B, 2, h, w]`
fn coords_grid(b: usize, h: usize, w: usize, device: &Device) -> Tensor<4> {
    let mut v = vec![0f32; 2 * h * w];
    for y in 0..h {
        for x in 0..w {
            v[y * w + x] = x as f32;
            v[h * w + y * w + x] = y as f32;
        }
    }
    tensor_from_vec(v, [1, 2, h, w], device).repeat_dim(0, b)
}
