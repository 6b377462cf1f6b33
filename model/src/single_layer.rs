//! The single-layer baseline ("baseline2", also stage 1 of the SLR training): fluid encoder with
//! Z and the partial-convolution decoder, no background layer and no alpha (official
//! `animating_softmax_splating.py: forward_flow`).

use burn::prelude::*;

use crate::splat::splat_sum;
use crate::{Checkpoint, FluidEncoder, PConvDecoder, SlrConfig, weights};

/// The single-layer baseline's architecture: the fluid encoder and the fluid decoder of an
/// [`SlrConfig`] (the other widths unused), and whether Z is clamped.
#[derive(Config, Debug, PartialEq)]
pub struct SingleLayerConfig {
    /// The widths (of the encoder and the fluid decoder).
    #[config(default = "SlrConfig::official_v1()")]
    pub widths: SlrConfig,
    /// Clamp `Z - max(Z)` to [-20, 20] (the official default).
    #[config(default = true)]
    pub clamp_z: bool,
}

impl SingleLayerConfig {
    /// The configuration of the baseline in `ckpt`: the widths as [`SlrConfig::from_checkpoint`]
    /// reads them; no clamp when its options contain `no_clamp_Z` (whatever its value: the
    /// official test is `"no_clamp_Z" in opt`).
    pub fn from_checkpoint(ckpt: &Checkpoint) -> crate::Result<Self> {
        Ok(Self {
            widths: SlrConfig::from_checkpoint(ckpt)?,
            clamp_z: ckpt.options().is_none_or(|o| o.get("no_clamp_Z").is_none()),
        })
    }

    /// A new one of this configuration, initialised as PyTorch does from seed 0
    /// ([`Self::init_seeded`] for another).
    pub fn init(&self, device: &Device) -> crate::Result<SingleLayer> {
        self.init_seeded(0, device)
    }

    /// A new baseline of this configuration, initialised as PyTorch does from `seed`
    /// ([`Checkpoint::fresh`]).
    pub fn init_seeded(&self, seed: u64, device: &Device) -> crate::Result<SingleLayer> {
        self.load_weights(&Checkpoint::fresh(seed, None), device)
    }

    /// `encoder.*` and `projector.*` of this configuration from `ckpt`.
    pub fn load_weights(&self, ckpt: &Checkpoint, device: &Device) -> crate::Result<SingleLayer> {
        self.widths.validate()?;
        Ok(SingleLayer {
            encoder: FluidEncoder::load(ckpt, &self.widths.encoder_channels(), device)?,
            projector: PConvDecoder::load(
                ckpt,
                weights::slr::FLUID_DECODER,
                &self.widths.fluid_decoder_channels(),
                device,
            )?,
            clamp_z: self.clamp_z,
        })
    }
}

/// Encoder + Z + pconv decoder.
#[derive(Module, Debug)]
pub struct SingleLayer {
    /// Fluid encoder with Z (`encoder`).
    pub encoder: FluidEncoder,
    /// Decoder (`projector`).
    pub projector: PConvDecoder,
    /// Clamp `Z - max(Z)` to [-20, 20] (the official default; off when the checkpoint's options
    /// contain `no_clamp_Z`, as the official `"no_clamp_Z" in opt` test does).
    #[module(skip)]
    pub clamp_z: bool,
}

/// The per-video part of the single-layer model.
#[derive(Clone, Debug)]
pub struct SingleLayerState {
    /// Fluid features F, `[B, C, H, W]`.
    pub features: Tensor<4>,
    /// `Z' = clamp(Z - max(Z), -20, 20)` (see [`SingleLayer::clamp_z`]), `[B, 1, H, W]`.
    pub z: Tensor<4>,
}

impl SingleLayer {
    /// Loads `encoder.*` and `projector.*`: the configuration from the checkpoint
    /// ([`SingleLayerConfig::from_checkpoint`]), then [`SingleLayerConfig::load`].
    pub fn load(ckpt: &Checkpoint, device: &Device) -> crate::Result<Self> {
        SingleLayerConfig::from_checkpoint(ckpt)?.load_weights(ckpt, device)
    }

    /// The per-video part: features and Z'.
    ///
    /// # Shapes
    /// `[B, 3, H, W]` (I0 in [-1, 1], H and W divisible by 4)
    pub fn encode(&self, image: Tensor<4>) -> crate::Result<SingleLayerState> {
        let enc = self.encoder.forward(image)?;
        let z = enc.z.clone() - enc.z.max().reshape([1, 1, 1, 1]);
        let z = if self.clamp_z {
            z.clamp(-20.0, 20.0)
        } else {
            z
        };
        Ok(SingleLayerState {
            features: enc.features,
            z,
        })
    }

    /// Frame `t` of `n` in [-1, 1], `[B, 3, H, W]`, from the displacements `D_f = Euler(M, t)`
    /// and `D_b = Euler(-M, n - t)` (pixels). The blend weight is `1 - t / n` (no clamp in the
    /// baseline).
    pub fn render(
        &self,
        state: &SingleLayerState,
        disp_fwd: Tensor<4>,
        disp_bwd: Tensor<4>,
        t: usize,
        n: usize,
    ) -> Tensor<4> {
        let alpha = (1.0 - t as f64 / n as f64) as f32;
        let ez = state.z.clone().exp();
        let source = Tensor::cat(vec![state.features.clone() * ez.clone(), ez], 1);
        let s = splat_sum(source.clone() * alpha, disp_fwd)
            + splat_sum(source * (1.0 - alpha), disp_bwd);
        let c = s.dims()[1];
        let features = s.clone().narrow(1, 0, c - 1) / s.narrow(1, c - 1, 1).clamp_min(1e-8);
        self.projector.forward(features).tanh()
    }
}
