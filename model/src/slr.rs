//! The SLR model (surface-based layered representation), test mode, in two parts: the
//! per-video [`Slr::encode`] and the per-frame [`Slr::render`] (official `forward_flow`).

use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use crate::splat::{composite, splat_sum};
use crate::{AlphaEncoder, BackgroundNet, Checkpoint, FluidEncoder, PConvDecoder, Result};

/// The five sub-networks of SLR v1.
#[derive(Module, Debug)]
pub struct Slr {
    /// Fluid encoder with Z (`encoder`).
    pub encoder: FluidEncoder,
    /// Background network (`net_bg`).
    pub net_bg: BackgroundNet,
    /// Alpha encoder (`net_alpha_encoder`).
    pub net_alpha_encoder: AlphaEncoder,
    /// Fluid decoder (`projector`).
    pub projector: PConvDecoder,
    /// Alpha refiner (`net_alpha_decoder`).
    pub net_alpha_decoder: PConvDecoder,
}

/// Everything computed once per video from `I0`.
#[derive(Clone, Debug)]
pub struct SlrState {
    /// Fluid features F, `[B, 64, H, W]`.
    pub features: Tensor<4>,
    /// `Z' = Z - max(Z)` (max over the whole tensor, no clamp at test time), `[B, 1, H, W]`.
    pub z: Tensor<4>,
    /// Raw background output, `[B, 3, H, W]`.
    pub bg_raw: Tensor<4>,
    /// Background layer `I_b = tanh(bg_raw)`, in [-1, 1], `[B, 3, H, W]`.
    pub background: Tensor<4>,
    /// Alpha encoder logits `L`, `[B, 2, H, W]`.
    pub alpha_logits: Tensor<4>,
    /// Background alpha `a_b = sigmoid(L[:, 0])`, `[B, 1, H, W]`.
    pub alpha_b: Tensor<4>,
    /// Fluid alpha logit `a_f = L[:, 1]` (kept raw), `[B, 1, H, W]`.
    pub alpha_f_logit: Tensor<4>,
    /// `A0 = sigmoid(a_f) / max(sigmoid(a_f) + a_b, 1e-8)`, `[B, 1, H, W]`.
    pub a0: Tensor<4>,
}

/// One rendered frame and its intermediates.
#[derive(Clone, Debug)]
pub struct SlrFrame {
    /// The 67-channel splat sum `S` (forward + backward).
    pub splat_sum: Tensor<4>,
    /// `F^ = S[0:64] / max(S[66], 1e-8)`.
    pub features: Tensor<4>,
    /// `a^ = S[64] / max(S[65], 1e-8)`.
    pub alpha_logit: Tensor<4>,
    /// Decoder output before tanh.
    pub decoder_raw: Tensor<4>,
    /// Fluid layer `I_f = tanh(decoder_raw)`, in [-1, 1].
    pub fluid: Tensor<4>,
    /// Refiner logit.
    pub refiner_logit: Tensor<4>,
    /// Refined fluid alpha `sigmoid(refiner_logit)`.
    pub alpha_f: Tensor<4>,
    /// Composite fluid alpha.
    pub composite_alpha: Tensor<4>,
    /// The frame `I_t` in [-1, 1], `[B, 3, H, W]`.
    pub image: Tensor<4>,
}

impl Slr {
    /// Loads the five sub-networks from an official SLR v1 checkpoint.
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        Ok(Self {
            encoder: FluidEncoder::load(ckpt, device)?,
            net_bg: BackgroundNet::load(ckpt, device)?,
            net_alpha_encoder: AlphaEncoder::load(ckpt, device)?,
            projector: PConvDecoder::load_fluid_decoder(ckpt, device)?,
            net_alpha_decoder: PConvDecoder::load_alpha_refiner(ckpt, device)?,
        })
    }

    /// The per-video part: encoder, Z', background and alpha encoder.
    ///
    /// # Shapes
    /// `[B, 3, H, W]` (I0 in [-1, 1], H and W divisible by 4)
    pub fn encode(&self, image: Tensor<4>) -> Result<SlrState> {
        // The three networks are independent: side by side, they fill the cores where one
        // network alone leaves them idle (its serial parts: normalisation, allocation).
        let device = image.device();
        let (enc, (bg_raw, alpha_logits)) = side_by_side(
            &device,
            || self.encoder.forward(image.clone()),
            || {
                side_by_side(
                    &device,
                    || self.net_bg.forward(image.clone()),
                    || self.net_alpha_encoder.forward(image.clone()),
                )
            },
        );
        let enc = enc?;
        let z = enc.z.clone() - enc.z.max().reshape([1, 1, 1, 1]);
        let alpha_b = sigmoid(alpha_logits.clone().narrow(1, 0, 1));
        let alpha_f_logit = alpha_logits.clone().narrow(1, 1, 1);
        let sf = sigmoid(alpha_f_logit.clone());
        let a0 = sf.clone() / (sf + alpha_b.clone()).clamp_min(1e-8);
        Ok(SlrState {
            features: enc.features,
            z,
            background: bg_raw.clone().tanh(),
            bg_raw,
            alpha_logits,
            alpha_b,
            alpha_f_logit,
            a0,
        })
    }

    /// The per-frame part for frame `t` of `n`, given the displacements `D_f = Euler(M, t)` and
    /// `D_b = Euler(-M, n - t)` (pixels, `[B, 2, H, W]`).
    pub fn render(
        &self,
        state: &SlrState,
        disp_fwd: Tensor<4>,
        disp_bwd: Tensor<4>,
        t: usize,
        n: usize,
    ) -> SlrFrame {
        let alpha = (1.0 - t as f64 / n as f64).clamp(1.0 / 600.0, 599.0 / 600.0) as f32;
        let ez = state.z.clone().exp();
        let ea = state.a0.clone().exp();
        let source = Tensor::cat(
            vec![
                state.features.clone() * ez.clone(),
                state.alpha_f_logit.clone() * ea.clone(),
                ea,
                ez,
            ],
            1,
        );
        let s = splat_sum(source.clone() * alpha, disp_fwd)
            + splat_sum(source * (1.0 - alpha), disp_bwd);
        let features = s.clone().narrow(1, 0, 64) / s.clone().narrow(1, 66, 1).clamp_min(1e-8);
        let alpha_logit = s.clone().narrow(1, 64, 1) / s.clone().narrow(1, 65, 1).clamp_min(1e-8);
        // The decoder and the refiner are independent: side by side, as in `encode`.
        let (decoder_raw, refiner_logit) = side_by_side(
            &features.device(),
            || self.projector.forward(features.clone()),
            || {
                self.net_alpha_decoder
                    .forward(Tensor::cat(vec![features.clone(), alpha_logit.clone()], 1))
            },
        );
        let fluid = decoder_raw.clone().tanh();
        let alpha_f = sigmoid(refiner_logit.clone());
        let (image, composite_alpha) = composite(
            fluid.clone(),
            alpha_f.clone(),
            state.background.clone(),
            state.alpha_b.clone(),
        );
        SlrFrame {
            splat_sum: s,
            features,
            alpha_logit,
            decoder_raw,
            fluid,
            refiner_logit,
            alpha_f,
            composite_alpha,
            image,
        }
    }
}

/// `(a(), b())`, side by side on the CPU's thread pool unless `device` trains (autodiff): Burn
/// keeps running state (NoiseBN's stored statistics, spectral norm's vectors) per thread, so a
/// training forward's updates must stay on the caller's thread.
fn side_by_side<A: Send, B: Send>(
    device: &Device,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if device.is_autodiff() {
        (a(), b())
    } else {
        rayon::join(a, b)
    }
}
