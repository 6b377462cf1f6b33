//! The DPT neck (reassemble, 3x3 projections, feature fusion) and the depth head of
//! `DepthAnythingForDepthEstimation`, as transformers implements them.

use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid};

use super::config::DepthAnythingConfig;
use crate::layers::{Conv, ConvSpec, ConvTranspose, Interpolation, interpolate};
use crate::{Checkpoint, Result};

/// One reassemble layer: a 1x1 projection to the neck's width, then the resize: `up`
/// (`ConvTranspose2d(c, c, f, stride f)`, `f` times finer), `down` (`Conv2d(c, c, 3,
/// stride 1/f, padding 1)`, coarser) or neither (factor 1).
#[derive(Module, Debug)]
struct Reassemble {
    projection: Conv,
    up: Option<ConvTranspose>,
    down: Option<Conv>,
}

/// The pre-activation residual unit: `x + conv2(relu(conv1(relu(x))))`.
#[derive(Module, Debug)]
struct Residual {
    convolution1: Conv,
    convolution2: Conv,
}

impl Residual {
    fn load(ckpt: &Checkpoint, p: &str, ch: usize, device: &Device) -> Result<Self> {
        Ok(Self {
            convolution1: Conv::load(
                ckpt,
                &format!("{p}.convolution1"),
                ConvSpec::same(ch, ch, 3),
                device,
            )?,
            convolution2: Conv::load(
                ckpt,
                &format!("{p}.convolution2"),
                ConvSpec::same(ch, ch, 3),
                device,
            )?,
        })
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = self.convolution1.forward_relu(relu(x.clone()));
        crate::cpu::add(x, self.convolution2.forward(y))
    }
}

/// One feature-fusion layer.
#[derive(Module, Debug)]
struct Fusion {
    projection: Conv,
    residual_layer1: Residual,
    residual_layer2: Residual,
}

impl Fusion {
    /// `fused` (coarser, or the first map), plus `feature` at the next resolution, resized to
    /// `size` (or x2) with `align_corners = True` and projected (in the other order: see the
    /// body).
    fn forward(
        &self,
        fused: Tensor<4>,
        feature: Option<Tensor<4>>,
        size: Option<[usize; 2]>,
    ) -> Tensor<4> {
        let [_, _, h, w] = fused.dims();
        let mut x = fused;
        if let Some(feature) = feature {
            let feature = if feature.dims()[2..] != [h, w] {
                interpolate(
                    feature,
                    [h, w],
                    Interpolation::Bilinear {
                        align_corners: false,
                    },
                )
            } else {
                feature
            };
            x = crate::cpu::add(x, self.residual_layer1.forward(feature));
        }
        let x = self.residual_layer2.forward(x);
        let size = size.unwrap_or([2 * h, 2 * w]);
        // The 1x1 projection runs before the resize, where transformers runs it after: each
        // resized value mixes one channel's pixels with weights that sum to 1, so the two
        // commute (to rounding, ~1e-7 relative), and projected first, the product runs on a
        // quarter of the pixels.
        let x = self.projection.forward(x);
        interpolate(
            x,
            size,
            Interpolation::Bilinear {
                align_corners: true,
            },
        )
    }
}

/// Reassemble stage, projections and fusion stage.
#[derive(Module, Debug)]
pub struct Neck {
    reassemble: Vec<Reassemble>,
    convs: Vec<Conv>,
    fusion: Vec<Fusion>,
}

impl Neck {
    /// Loads `neck.` for `c`.
    pub fn load(ckpt: &Checkpoint, c: &DepthAnythingConfig, device: &Device) -> Result<Self> {
        let fusion_ch = c.fusion_hidden_size;
        let mut reassemble = Vec::new();
        let mut convs = Vec::new();
        let mut fusion = Vec::new();
        for (i, (&ch, &factor)) in c
            .neck_hidden_sizes
            .iter()
            .zip(&c.reassemble_factors)
            .enumerate()
        {
            let p = format!("neck.reassemble_stage.layers.{i}");
            let projection = Conv::load(
                ckpt,
                &format!("{p}.projection"),
                ConvSpec::same(c.reassemble_hidden_size, ch, 1),
                device,
            )?;
            let up = if factor > 1.0 {
                Some(ConvTranspose::load(
                    ckpt,
                    &format!("{p}.resize"),
                    [ch, ch, factor as usize],
                    device,
                )?)
            } else {
                None
            };
            let down = if factor < 1.0 {
                Some(Conv::load(
                    ckpt,
                    &format!("{p}.resize"),
                    ConvSpec::same(ch, ch, 3).stride((1.0 / factor).round() as usize),
                    device,
                )?)
            } else {
                None
            };
            reassemble.push(Reassemble {
                projection,
                up,
                down,
            });
            convs.push(Conv::load(
                ckpt,
                &format!("neck.convs.{i}"),
                ConvSpec::same(ch, fusion_ch, 3).no_bias(),
                device,
            )?);
            let p = format!("neck.fusion_stage.layers.{i}");
            fusion.push(Fusion {
                projection: Conv::load(
                    ckpt,
                    &format!("{p}.projection"),
                    ConvSpec::same(fusion_ch, fusion_ch, 1),
                    device,
                )?,
                // The first fusion layer has no feature to add: its residual_layer1 exists
                // in the file but is never run, as in transformers.
                residual_layer1: Residual::load(
                    ckpt,
                    &format!("{p}.residual_layer1"),
                    fusion_ch,
                    device,
                )?,
                residual_layer2: Residual::load(
                    ckpt,
                    &format!("{p}.residual_layer2"),
                    fusion_ch,
                    device,
                )?,
            });
        }
        Ok(Self {
            reassemble,
            convs,
            fusion,
        })
    }

    /// The fused maps, coarsest first: each at the next feature's resolution, the last at
    /// twice the finest feature's.
    ///
    /// # Shapes
    /// `states [[B, 1 + h w, C]; n] -> [[B, fusion, ., .]; n]`
    pub fn forward(&self, states: Vec<Tensor<3>>, [h, w]: [usize; 2]) -> Vec<Tensor<4>> {
        let features: Vec<Tensor<4>> = states
            .into_iter()
            .zip(&self.reassemble)
            .zip(&self.convs)
            .map(|((s, r), conv)| {
                let n = s.dims()[1];
                // The patch tokens as a [B, C, h, w] grid, projected as tokens (no copy).
                let x = r.projection.forward_tokens(s.narrow(1, 1, n - 1), [h, w]);
                let x = match (&r.up, &r.down) {
                    (Some(up), _) => up.forward(x),
                    (None, Some(down)) => down.forward(x),
                    (None, None) => x,
                };
                conv.forward(x)
            })
            .collect();
        let rev: Vec<Tensor<4>> = features.into_iter().rev().collect();
        let size_of = |t: &Tensor<4>| {
            let d = t.dims();
            [d[2], d[3]]
        };
        let n = rev.len();
        let mut fused = Vec::with_capacity(n);
        let mut x = self.fusion[0].forward(rev[0].clone(), None, Some(size_of(&rev[1])));
        fused.push(x.clone());
        for i in 1..n {
            let size = (i + 1 < n).then(|| size_of(&rev[i + 1]));
            x = self.fusion[i].forward(x, Some(rev[i].clone()), size);
            fused.push(x.clone());
        }
        fused
    }
}

/// The depth head: conv 3x3 (halving), bilinear to the input's size, conv 3x3, ReLU,
/// conv 1x1 to one channel, ReLU (relative) or sigmoid x max depth (metric).
#[derive(Module, Debug)]
pub struct Head {
    conv1: Conv,
    conv2: Conv,
    conv3: Conv,
    #[module(skip)]
    metric: Option<f64>,
    #[module(skip)]
    in_index: i64,
}

impl Head {
    /// Loads `head.` for `c`.
    pub fn load(ckpt: &Checkpoint, c: &DepthAnythingConfig, device: &Device) -> Result<Self> {
        let f = c.fusion_hidden_size;
        Ok(Self {
            conv1: Conv::load(ckpt, "head.conv1", ConvSpec::same(f, f / 2, 3), device)?,
            conv2: Conv::load(
                ckpt,
                "head.conv2",
                ConvSpec::same(f / 2, c.head_hidden_size, 3),
                device,
            )?,
            conv3: Conv::load(
                ckpt,
                "head.conv3",
                ConvSpec::same(c.head_hidden_size, 1, 1),
                device,
            )?,
            metric: c.metric.then_some(c.max_depth),
            in_index: c.head_in_index,
        })
    }

    /// # Shapes
    /// `fused [[B, F, ., .]; n] -> [B, size[0], size[1]]`
    pub fn forward(&self, fused: Vec<Tensor<4>>, size: [usize; 2]) -> Tensor<3> {
        let n = fused.len() as i64;
        let i = if self.in_index < 0 {
            n + self.in_index
        } else {
            self.in_index
        };
        let x = fused[i as usize].clone();
        let x = self.conv1.forward(x);
        let x = interpolate(
            x,
            size,
            Interpolation::Bilinear {
                align_corners: true,
            },
        );
        let x = self.conv2.forward_relu(x);
        let x = self.conv3.forward(x);
        let x = match self.metric {
            None => relu(x),
            Some(max) => sigmoid(x) * max,
        };
        let [b, _, h, w] = x.dims();
        x.reshape([b, h, w])
    }
}
