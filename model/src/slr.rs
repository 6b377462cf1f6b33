//! The SLR model (surface-based layered representation), test mode, in two parts: the
//! per-video [`Slr::encode`] and the per-frame [`Slr::render`] (official `forward_flow`).

use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use crate::splat::{composite, splat_sum};
use crate::weights::{self, join, resnet_block};
use crate::{AlphaEncoder, BackgroundNet, Checkpoint, Error, FluidEncoder, PConvDecoder};

/// The SLR v1 architecture: the channel widths of its five sub-networks.
/// [`SlrConfig::official_v1`] is the released one (the official `resnet_256W8UpDown64*` model
/// types with `out_channel = 65`); other widths make a smaller or larger model to train from
/// scratch, which [`SlrConfig::from_checkpoint`] recognises again from its weights.
///
/// Saved and read as JSON with Burn's [`Config`] (`save`, `load`).
#[derive(Config, Debug, PartialEq)]
pub struct SlrConfig {
    /// Channels of the fluid features F. The fluid encoder outputs F and Z, so the official
    /// `out_channel` is `features + 1`.
    #[config(default = 64)]
    pub features: usize,
    /// Output widths of the first seven blocks of the fluid encoder and the alpha encoder
    /// (`ResNetEncoder`, every block at full resolution); their eighth block outputs F and Z,
    /// resp. the two alpha logits.
    #[config(default = "[32, 32, 32, 64, 64, 64, 64]")]
    pub encoder_widths: [usize; 7],
    /// Output widths of the first seven blocks of the "UpDown" layout (full, /2, /4, /4, /2,
    /// full, full, full) of the background network and both decoders; their eighth block
    /// outputs 3 channels (background, fluid), resp. 1 (the refined alpha).
    #[config(default = "[64, 128, 256, 256, 128, 128, 128]")]
    pub up_down_widths: [usize; 7],
}

impl SlrConfig {
    /// The released SLR v1 (every official checkpoint).
    pub fn official_v1() -> Self {
        Self::new()
    }

    /// The configuration of the SLR in `ckpt`: the official one, with the feature count from
    /// the options' `out_channel` and every width the stored weights show (the output width of
    /// each block's first convolution), so that a checkpoint of other widths loads as it was
    /// trained. A fresh checkpoint gives [`SlrConfig::official_v1`].
    pub fn from_checkpoint(ckpt: &Checkpoint) -> crate::Result<Self> {
        let mut config = Self::official_v1();
        if let Some(out) = ckpt.option_usize("out_channel") {
            if out < 2 {
                return Err(Error::Checkpoint {
                    path: ckpt.path().to_path_buf(),
                    reason: format!("its option out_channel = {out} leaves no fluid feature"),
                });
            }
            config.features = out - 1;
        }
        // The output width of block `block`'s first convolution `conv` in the stack `prefix`.
        let width = |prefix: &str, conv: &str, block: usize| {
            ckpt.tensors()
                .get(&join(&[
                    prefix,
                    &block.to_string(),
                    conv,
                    weights::conv::WEIGHT_ORIG,
                ]))
                .map(|t| t.shape[0])
        };
        for i in 0..7 {
            if let Some(w) = width(weights::slr::ENCODER, resnet_block::CONV_A, i) {
                config.encoder_widths[i] = w;
            }
            // The background network where there is one, else the fluid decoder (the
            // single-layer baseline).
            let up_down = width(weights::slr::BACKGROUND, resnet_block::CONV_A, i)
                .or_else(|| width(weights::slr::FLUID_DECODER, weights::pconv_block::CONV_A, i));
            if let Some(w) = up_down {
                config.up_down_widths[i] = w;
            }
        }
        if let Some(w) = width(weights::slr::ENCODER, resnet_block::CONV_A, 7) {
            if ckpt.option_usize("out_channel").is_some_and(|o| o != w) {
                return Err(Error::Checkpoint {
                    path: ckpt.path().to_path_buf(),
                    reason: format!(
                        "its options say out_channel = {}, its encoder outputs {w} channels",
                        config.features + 1
                    ),
                });
            }
            config.features = w.saturating_sub(1);
        }
        config.validate()?;
        Ok(config)
    }

    /// Checks that every width is positive.
    pub fn validate(&self) -> crate::Result<()> {
        let zero = self.features == 0
            || self.encoder_widths.contains(&0)
            || self.up_down_widths.contains(&0);
        if zero {
            return Err(Error::Architecture {
                network: "SLR".into(),
                reason: format!("every width must be at least 1: {self:?}"),
            });
        }
        Ok(())
    }

    /// Channel widths of the fluid encoder: `3 -> encoder_widths -> features + 1`.
    pub fn encoder_channels(&self) -> [usize; 9] {
        stack(3, &self.encoder_widths, self.features + 1)
    }

    /// Channel widths of the alpha encoder: `3 -> encoder_widths -> 2`.
    pub fn alpha_encoder_channels(&self) -> [usize; 9] {
        stack(3, &self.encoder_widths, 2)
    }

    /// Channel widths of the background network: `3 -> up_down_widths -> 3`.
    pub fn background_channels(&self) -> [usize; 9] {
        stack(3, &self.up_down_widths, 3)
    }

    /// Channel widths of the fluid decoder: `features -> up_down_widths -> 3`.
    pub fn fluid_decoder_channels(&self) -> [usize; 9] {
        stack(self.features, &self.up_down_widths, 3)
    }

    /// Channel widths of the alpha refiner: `features + 1 -> up_down_widths -> 1` (it reads F^
    /// and the splatted alpha logit).
    pub fn alpha_refiner_channels(&self) -> [usize; 9] {
        stack(self.features + 1, &self.up_down_widths, 1)
    }

    /// A new SLR of this configuration, initialised as PyTorch does
    /// ([`Checkpoint::fresh`] with seed 0; [`SlrConfig::init_seeded`] for another seed).
    pub fn init(&self, device: &Device) -> crate::Result<Slr> {
        self.init_seeded(0, device)
    }

    /// [`SlrConfig::init`] from `seed`: same seed, same weights.
    pub fn init_seeded(&self, seed: u64, device: &Device) -> crate::Result<Slr> {
        self.load_weights(&Checkpoint::fresh(seed, None), device)
    }

    /// The five sub-networks of this configuration from `ckpt`, under the official keys
    /// ([`weights::slr`]): a missing key or a shape other than this configuration's is an
    /// error naming the key.
    pub fn load_weights(&self, ckpt: &Checkpoint, device: &Device) -> crate::Result<Slr> {
        self.validate()?;
        Ok(Slr {
            encoder: FluidEncoder::load(ckpt, &self.encoder_channels(), device)?,
            net_bg: BackgroundNet::load(ckpt, &self.background_channels(), device)?,
            net_alpha_encoder: AlphaEncoder::load(ckpt, &self.alpha_encoder_channels(), device)?,
            projector: PConvDecoder::load(
                ckpt,
                weights::slr::FLUID_DECODER,
                &self.fluid_decoder_channels(),
                device,
            )?,
            net_alpha_decoder: PConvDecoder::load(
                ckpt,
                weights::slr::ALPHA_REFINER,
                &self.alpha_refiner_channels(),
                device,
            )?,
        })
    }
}

/// `[first, widths.., last]`.
fn stack(first: usize, widths: &[usize; 7], last: usize) -> [usize; 9] {
    let mut c = [first; 9];
    c[1..8].copy_from_slice(widths);
    c[8] = last;
    c
}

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
    /// Fluid features F, `[B, C, H, W]` (C = [`SlrConfig::features`], officially 64).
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
    /// The splat sum `S` (forward + backward) of `[F e^Z, a_f e^A0, e^A0, e^Z]`: C + 3
    /// channels (67 officially).
    pub splat_sum: Tensor<4>,
    /// `F^ = S[0:C] / max(S[C + 2], 1e-8)`.
    pub features: Tensor<4>,
    /// `a^ = S[C] / max(S[C + 1], 1e-8)`.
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
    /// Loads the five sub-networks from an SLR v1 checkpoint: its configuration
    /// ([`SlrConfig::from_checkpoint`]), then [`SlrConfig::load`].
    pub fn load(ckpt: &Checkpoint, device: &Device) -> crate::Result<Self> {
        SlrConfig::from_checkpoint(ckpt)?.load_weights(ckpt, device)
    }

    /// The configuration this model was built with (read from its weights' shapes).
    pub fn config(&self) -> SlrConfig {
        let out = |b: &crate::layers::ResNetBlock| b.conv_a.out_channels();
        let mut encoder_widths = [0; 7];
        let mut up_down_widths = [0; 7];
        for i in 0..7 {
            encoder_widths[i] = out(&self.encoder.gblocks[i]);
            up_down_widths[i] = out(&self.net_bg.eblocks[i]);
        }
        SlrConfig {
            features: out(&self.encoder.gblocks[7]) - 1,
            encoder_widths,
            up_down_widths,
        }
    }

    /// The per-video part: encoder, Z', background and alpha encoder.
    ///
    /// # Shapes
    /// `[B, 3, H, W]` (I0 in [-1, 1], H and W divisible by 4)
    pub fn encode(&self, image: Tensor<4>) -> crate::Result<SlrState> {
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
        let c = state.features.dims()[1];
        let features = s.clone().narrow(1, 0, c) / s.clone().narrow(1, c + 2, 1).clamp_min(1e-8);
        let alpha_logit = s.clone().narrow(1, c, 1) / s.clone().narrow(1, c + 1, 1).clamp_min(1e-8);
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
