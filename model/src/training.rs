//! The training-mode forward passes for a triplet `(I_s, I_t, I_e)`, as the official training
//! computes them (`animating_softmax_splating.py: forward` for the single layer,
//! `animating_softmax_splating_2layers_alpha_seperate.py: forward` for SLR). Run them on an
//! autodiff device so that the blocks use batch statistics, noise and power iteration.
//!
//! Unlike the test-mode forward, the backward splat takes the features (and, for SLR, the fluid
//! alpha logit) of the **end** frame `I_e`, and `Z - max(Z)` is clamped to [-20, 20].

use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use crate::splat::{composite, splat_sum};
use crate::{BackgroundNet, Result, SingleLayer, Slr};

/// One training triplet at working size `W`.
#[derive(Clone, Debug)]
pub struct Triplet {
    /// `I_s`, `[B, 3, W, W]` in [-1, 1].
    pub start: Tensor<4>,
    /// `I_e`, `[B, 3, W, W]` in [-1, 1].
    pub end: Tensor<4>,
    /// `D_f = Euler(M, t - s)`, `[B, 2, W, W]` pixels.
    pub disp_fwd: Tensor<4>,
    /// `D_b = Euler(-M, e + 1 - t)`, `[B, 2, W, W]` pixels.
    pub disp_bwd: Tensor<4>,
    /// `(s, t, e)` per item.
    pub index: Vec<[usize; 3]>,
}

impl Triplet {
    /// The blend weight `1 - (t - s) / (e - s + 1)` per item, `[B, 1, 1, 1]`, optionally clamped
    /// to [1/600, 599/600] (SLR clamps, the single layer does not).
    pub fn blend(&self, clamp: bool, device: &Device) -> Tensor<4> {
        let a: Vec<f32> = self
            .index
            .iter()
            .map(|&[s, t, e]| {
                let a = 1.0 - (t as f64 - s as f64) / (e as f64 - s as f64 + 1.0);
                (if clamp {
                    a.clamp(1.0 / 600.0, 599.0 / 600.0)
                } else {
                    a
                }) as f32
            })
            .collect();
        let b = a.len();
        crate::tensor_from_vec(a, [b, 1, 1, 1], device)
    }
}

/// `Z - max(Z)` (max over the whole batch tensor), clamped to [-20, 20] when `clamp`.
fn normalise_z(z: Tensor<4>, clamp: bool) -> Tensor<4> {
    let z = z.clone() - z.max().reshape([1, 1, 1, 1]);
    if clamp { z.clamp(-20.0, 20.0) } else { z }
}

impl SingleLayer {
    /// The predicted middle frame `I_t` in [-1, 1], `[B, 3, W, W]`.
    pub fn forward_train(&self, x: &Triplet) -> Result<Tensor<4>> {
        let device = x.start.device();
        let alpha = x.blend(false, &device);
        let fs = self.encoder.forward(x.start.clone())?;
        let fe = self.encoder.forward(x.end.clone())?;
        let c = fs.features.dims()[1];
        let zs = normalise_z(fs.z, self.clamp_z).exp();
        let ze = normalise_z(fe.z, self.clamp_z).exp();
        let src_f = Tensor::cat(vec![fs.features * zs.clone(), zs], 1) * alpha.clone();
        let src_b = Tensor::cat(vec![fe.features * ze.clone(), ze], 1) * (-alpha + 1.0);
        let s = splat_sum(src_f, x.disp_fwd.clone()) + splat_sum(src_b, x.disp_bwd.clone());
        let features = s.clone().narrow(1, 0, c) / s.narrow(1, c, 1).clamp_min(1e-8);
        Ok(self.projector.forward(features).tanh())
    }
}

/// What the SLR training forward produces (names of the official `pred_dict` in brackets).
#[derive(Clone, Debug)]
pub struct SlrTrainOutput {
    /// The composite `I_t` in [-1, 1] (`PredImg`).
    pub image: Tensor<4>,
    /// The fluid layer (`FluidImg`).
    pub fluid: Tensor<4>,
    /// The background layer of `I_s` (`BGImg_f`).
    pub background: Tensor<4>,
    /// `sigmoid(a_f)` of `I_s`, `[B, 1, W, W]` (`AlphaFluid_f`).
    pub alpha_fluid: Tensor<4>,
    /// The raw fluid alpha logit `a_f` of `I_s`.
    pub alpha_fluid_logit: Tensor<4>,
    /// `a_b` of `I_s` (`AlphaBG_f`).
    pub alpha_b: Tensor<4>,
    /// `CompositeFluidAlpha_I0 = sigmoid(a_f) / max(sigmoid(a_f) + a_b, 1e-8)`.
    pub composite_alpha0: Tensor<4>,
    /// The splatted, normalised fluid alpha logit (`alpha_fluid`).
    pub splatted_alpha: Tensor<4>,
    /// Where anything landed, `Z` weight sum > 1e-8 (`alpha_fluid_mask`), detached.
    pub landed: Tensor<4>,
    /// The refiner's raw output (`gen_fluid_alpha_raw`).
    pub refined_alpha_logit: Tensor<4>,
}

impl Slr {
    /// The SLR training forward (`use_alpha0_as_blending_weight`, the released configuration).
    pub fn forward_train(&self, x: &Triplet) -> Result<SlrTrainOutput> {
        let device = x.start.device();
        let alpha = x.blend(true, &device);
        let fs = self.encoder.forward(x.start.clone())?;
        let fe = self.encoder.forward(x.end.clone())?;
        let background = self.net_bg.forward(x.start.clone()).tanh();
        let ls = self.net_alpha_encoder.forward(x.start.clone());
        let le = self.net_alpha_encoder.forward(x.end.clone());
        let alpha_b = sigmoid(ls.clone().narrow(1, 0, 1));
        let alpha_fluid_logit = ls.narrow(1, 1, 1);
        let alpha_fluid_logit_end = le.narrow(1, 1, 1);
        let alpha_fluid = sigmoid(alpha_fluid_logit.clone());
        let composite_alpha0 =
            alpha_fluid.clone() / (alpha_fluid.clone() + alpha_b.clone()).clamp_min(1e-8);
        let ea = composite_alpha0.clone().exp();
        // Channels of the splatted stack: C features, the alpha logit, its weight, Z.
        let c = fs.features.dims()[1];
        let zs = normalise_z(fs.z, true).exp();
        let ze = normalise_z(fe.z, true).exp();
        let src_f = Tensor::cat(
            vec![
                fs.features * zs.clone(),
                alpha_fluid_logit.clone() * ea.clone(),
                ea.clone(),
                zs,
            ],
            1,
        ) * alpha.clone();
        let src_b = Tensor::cat(
            vec![
                fe.features * ze.clone(),
                alpha_fluid_logit_end * ea.clone(),
                ea,
                ze,
            ],
            1,
        ) * (-alpha + 1.0);
        let s = splat_sum(src_f, x.disp_fwd.clone()) + splat_sum(src_b, x.disp_bwd.clone());
        let z_sum = s.clone().narrow(1, c + 2, 1);
        let landed = z_sum.clone().greater_elem(1e-8).float().detach();
        let features = s.clone().narrow(1, 0, c) / z_sum.clamp_min(1e-8);
        let splatted_alpha = s.clone().narrow(1, c, 1) / s.narrow(1, c + 1, 1).clamp_min(1e-8);
        let fluid = self.projector.forward(features.clone()).tanh();
        let refined_alpha_logit = self
            .net_alpha_decoder
            .forward(Tensor::cat(vec![features, splatted_alpha.clone()], 1));
        let (image, _) = composite(
            fluid.clone(),
            sigmoid(refined_alpha_logit.clone()),
            background.clone(),
            alpha_b.clone(),
        );
        Ok(SlrTrainOutput {
            image,
            fluid,
            background,
            alpha_fluid,
            alpha_fluid_logit,
            alpha_b,
            composite_alpha0,
            splatted_alpha,
            landed,
            refined_alpha_logit,
        })
    }
}

impl BackgroundNet {
    /// The background layer `tanh(net_bg(I))` in [-1, 1] (stage 2 trains it against the clip's
    /// averaged frame).
    pub fn background(&self, image: Tensor<4>) -> Tensor<4> {
        self.forward(image).tanh()
    }
}
