//! RAFT's feature and context encoders (torchvision's `FeatureEncoder` with `ResidualBlock`s):
//! a 7x7 stride-2 stem, three pairs of residual blocks (strides 1, 2, 2), a 1x1 projection;
//! 1/8 of the input's resolution. The feature encoder normalises by instance statistics,
//! the context encoder by its stored batch statistics (eval mode).

use burn::prelude::*;

use crate::layers::{Conv, ConvSpec};
use crate::{Checkpoint, Result};

/// The normalisation after a convolution: eval-mode `BatchNorm2d` folded into one scale
/// (`weight / sqrt(running_var + eps)`) and shift (`bias - running_mean * scale`) per
/// channel, or, without them, `InstanceNorm2d` without affine parameters (eps 1e-5).
#[derive(Module, Debug)]
pub struct Norm {
    batch: Option<(Tensor<1>, Tensor<1>)>,
}

/// Which normalisation an encoder uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NormKind {
    /// Instance normalisation (the feature encoder).
    Instance,
    /// Batch normalisation (the context encoder).
    Batch,
}

impl Norm {
    fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        kind: NormKind,
        channels: usize,
        device: &Device,
    ) -> Result<Self> {
        Ok(match kind {
            NormKind::Instance => Self { batch: None },
            NormKind::Batch => {
                let get = |name: &str| ckpt.get(&format!("{prefix}.{name}"), &[channels]);
                let (w, b) = (get("weight")?, get("bias")?);
                let (mean, var) = (get("running_mean")?, get("running_var")?);
                ckpt.mark_used(&format!("{prefix}.num_batches_tracked"));
                let scale: Vec<f32> = w
                    .data
                    .iter()
                    .zip(&var.data)
                    .map(|(w, v)| w / (v + 1e-5).sqrt())
                    .collect();
                let shift: Vec<f32> = b
                    .data
                    .iter()
                    .zip(&mean.data)
                    .zip(&scale)
                    .map(|((b, m), s)| b - m * s)
                    .collect();
                Self {
                    batch: Some((
                        crate::tensor_from_vec(scale, [channels], device),
                        crate::tensor_from_vec(shift, [channels], device),
                    )),
                }
            }
        })
    }

    fn forward(&self, x: Tensor<4>, relu: bool) -> Tensor<4> {
        match &self.batch {
            None => crate::cpu::instance_norm(x, relu),
            Some((scale, shift)) => {
                crate::cpu::channel_affine(x, scale.clone(), shift.clone(), relu)
            }
        }
    }
}

/// torchvision's `Conv2dNormActivation`: convolution (with bias), normalisation, ReLU.
#[derive(Module, Debug)]
struct ConvNorm {
    conv: Conv,
    norm: Norm,
}

impl ConvNorm {
    fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        spec: ConvSpec,
        kind: NormKind,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            conv: Conv::load(ckpt, &format!("{prefix}.0"), spec, device)?,
            norm: Norm::load(ckpt, &format!("{prefix}.1"), kind, spec.c_out, device)?,
        })
    }

    fn forward(&self, x: Tensor<4>, relu: bool) -> Tensor<4> {
        self.norm.forward(self.conv.forward(x), relu)
    }
}

/// `ResidualBlock`: `relu(down(x) + cnr2(cnr1(x)))`.
#[derive(Module, Debug)]
struct ResidualBlock {
    convnormrelu1: ConvNorm,
    convnormrelu2: ConvNorm,
    downsample: Option<ConvNorm>,
}

impl ResidualBlock {
    fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        [c_in, c_out, stride]: [usize; 3],
        kind: NormKind,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            convnormrelu1: ConvNorm::load(
                ckpt,
                &format!("{prefix}.convnormrelu1"),
                ConvSpec::same(c_in, c_out, 3).stride(stride),
                kind,
                device,
            )?,
            convnormrelu2: ConvNorm::load(
                ckpt,
                &format!("{prefix}.convnormrelu2"),
                ConvSpec::same(c_out, c_out, 3),
                kind,
                device,
            )?,
            downsample: if stride == 1 {
                None
            } else {
                Some(ConvNorm::load(
                    ckpt,
                    &format!("{prefix}.downsample"),
                    ConvSpec::same(c_in, c_out, 1).stride(stride),
                    kind,
                    device,
                )?)
            },
        })
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = self.convnormrelu1.forward(x.clone(), true);
        let y = self.convnormrelu2.forward(y, true);
        let x = match &self.downsample {
            Some(d) => d.forward(x, false),
            None => x,
        };
        burn::tensor::activation::relu(x + y)
    }
}

/// The channel widths of `raft_large`'s encoders: stem, the three block pairs, the output.
pub const LAYERS: [usize; 5] = [64, 64, 96, 128, 256];
/// Their strides: stem, then the first block of each pair.
pub const STRIDES: [usize; 4] = [2, 1, 2, 2];

/// `FeatureEncoder` (input downsampled by 8).
#[derive(Module, Debug)]
pub struct FeatureEncoder {
    stem: ConvNorm,
    blocks: Vec<ResidualBlock>,
    conv: Conv,
}

impl FeatureEncoder {
    /// Loads `prefix.` (`feature_encoder` or `context_encoder`).
    pub fn load(ckpt: &Checkpoint, prefix: &str, kind: NormKind, device: &Device) -> Result<Self> {
        let stem = ConvNorm::load(
            ckpt,
            &format!("{prefix}.convnormrelu"),
            ConvSpec::same(3, LAYERS[0], 7).stride(STRIDES[0]),
            kind,
            device,
        )?;
        let mut blocks = Vec::new();
        for layer in 1..=3 {
            let (c_in, c_out) = (LAYERS[layer - 1], LAYERS[layer]);
            for (i, (from, stride)) in [(c_in, STRIDES[layer]), (c_out, 1)].into_iter().enumerate()
            {
                blocks.push(ResidualBlock::load(
                    ckpt,
                    &format!("{prefix}.layer{layer}.{i}"),
                    [from, c_out, stride],
                    kind,
                    device,
                )?);
            }
        }
        let conv = Conv::load(
            ckpt,
            &format!("{prefix}.conv"),
            ConvSpec::same(LAYERS[3], LAYERS[4], 1),
            device,
        )?;
        Ok(Self { stem, blocks, conv })
    }

    /// # Shapes
    /// `[B, 3, H, W] -> [B, 256, H / 8, W / 8]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let mut x = self.stem.forward(x, true);
        for block in &self.blocks {
            x = block.forward(x);
        }
        self.conv.forward(x)
    }
}
