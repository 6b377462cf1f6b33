//! SPADE (Park et al., CVPR 2019) as the official motion net uses it (`networks.py: SPADE`).

use burn::prelude::*;

use super::{Conv2d, resize_bilinear, resize_nearest};
use crate::weights::{join, spade as keys};
use crate::{Checkpoint, Result};

/// Channels of the conditioning map: RGB, the fluid mask, the hint's two motion channels.
pub const CONDITION_CHANNELS: usize = 6;

/// `InstanceNorm(h)` (no affine, eps 1e-5, biased variance) `* (1 + gamma) + beta`, with
/// `gamma, beta = Conv3x3(N -> C)(ReLU(Conv3x3(6 -> N)(x_r)))` (N = `hidden`, officially 128) and `x_r` the 6-channel
/// conditioning map `[RGB, mask, hint]` resized to h's size: RGB and hint bilinear
/// (`align_corners = False`, no antialias), the mask nearest.
///
/// Keys: `mlp_shared.0`, `mlp_gamma`, `mlp_beta` (plain convolutions with bias).
#[derive(Module, Debug)]
pub struct Spade {
    /// `6 -> N`.
    pub mlp_shared: Conv2d,
    /// `N -> C`.
    pub mlp_gamma: Conv2d,
    /// `N -> C`.
    pub mlp_beta: Conv2d,
}

impl Spade {
    /// Loads the SPADE layer at `prefix` for `channels` channels with `hidden` channels in its
    /// shared convolution (the official `nhidden = 128`).
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        channels: usize,
        hidden: usize,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            mlp_shared: Conv2d::load_plain(
                ckpt,
                &join(&[prefix, keys::SHARED]),
                [CONDITION_CHANNELS, hidden, 3],
                1,
                device,
            )?,
            mlp_gamma: Conv2d::load_plain(
                ckpt,
                &join(&[prefix, keys::GAMMA]),
                [hidden, channels, 3],
                1,
                device,
            )?,
            mlp_beta: Conv2d::load_plain(
                ckpt,
                &join(&[prefix, keys::BETA]),
                [hidden, channels, 3],
                1,
                device,
            )?,
        })
    }

    /// # Shapes
    /// `h [B, C, H, W]`, `cond [B, 6, H0, W0]` `-> [B, C, H, W]`
    pub fn forward(&self, h: Tensor<4>, cond: &Tensor<4>) -> Tensor<4> {
        let [_, _, hh, ww] = h.dims();
        let cond = condition(cond, [hh, ww]);
        self.forward_conditioned(h, cond)
    }

    /// [`Self::forward`] with the conditioning map already at h's size ([`condition`]), so that
    /// the layers of one scale share one resize.
    ///
    /// # Shapes
    /// `h [B, C, H, W]`, `cond [B, 6, H, W]` `-> [B, C, H, W]`
    pub fn forward_conditioned(&self, h: Tensor<4>, cond: Tensor<4>) -> Tensor<4> {
        let [_, _, hh, ww] = h.dims();
        let actv = self.mlp_shared.forward_relu(cond);
        if crate::cpu::native(&actv) {
            // Inference on the CPU: gamma and beta feed one fused normalisation pass. Where
            // the image is larger than a filter (`128 x 3 x 3` values), they are one convolution
            // (one input transform, one wider gemm) of the stacked filters, whose transformed
            // kernel is kept; on small images, where the filters are most of the work, two
            // convolutions and their outputs joined.
            let [c_out, c_in, kh, kw] = self.mlp_gamma.weight.dims();
            let gamma_beta = if hh * ww > c_in * kh * kw {
                let bias = match (&self.mlp_gamma.bias, &self.mlp_beta.bias) {
                    (Some(g), Some(b)) => Some(Tensor::cat(vec![g.val(), b.val()], 0)),
                    _ => None,
                };
                let (p, st) = (self.mlp_gamma.padding, self.mlp_gamma.stride);
                crate::cpu::conv2d_stacked(
                    actv,
                    &[self.mlp_gamma.weight.val(), self.mlp_beta.weight.val()],
                    bias,
                    burn::tensor::ops::ConvOptions::new([st, st], [p, p], [1, 1], 1),
                )
            } else {
                Tensor::cat(
                    vec![
                        self.mlp_gamma.forward(actv.clone()),
                        self.mlp_beta.forward(actv),
                    ],
                    1,
                )
            };
            if let Some(out) = crate::cpu::modulate(&h, &gamma_beta) {
                return out;
            }
            let gamma = gamma_beta.clone().narrow(1, 0, c_out);
            let beta = gamma_beta.narrow(1, c_out, c_out);
            return instance_norm(h) * (gamma + 1.0) + beta;
        }
        let gamma = self.mlp_gamma.forward(actv.clone());
        let beta = self.mlp_beta.forward(actv);
        instance_norm(h) * (gamma + 1.0) + beta
    }
}

/// The conditioning map `[RGB, mask, hint]` resized to `size` as SPADE does: RGB and hint
/// bilinear (`align_corners = False`, no antialias), the mask nearest.
///
/// # Shapes
/// `[B, 6, H0, W0] -> [B, 6, size[0], size[1]]`
pub fn condition(cond: &Tensor<4>, size: [usize; 2]) -> Tensor<4> {
    let c = cond.clone();
    Tensor::cat(
        vec![
            resize_bilinear(c.clone().narrow(1, 0, 3), size),
            resize_nearest(c.clone().narrow(1, 3, 1), size),
            resize_bilinear(c.narrow(1, 4, 2), size),
        ],
        1,
    )
}

/// Instance normalisation without affine parameters: per sample and channel, over H and W,
/// biased variance, eps 1e-5.
pub fn instance_norm(x: Tensor<4>) -> Tensor<4> {
    crate::cpu::instance_norm(x, false)
}
