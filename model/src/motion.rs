//! The motion translator `SPADEUnet4MaskMotion` (`architectures.py`, num_filters = 32), which
//! refines a hint-derived motion into a natural flow.

use burn::prelude::*;
use burn::tensor::activation::{leaky_relu, relu};

use crate::layers::{CONDITION_CHANNELS, Conv2d, Spade, bilinear_up2, condition, nearest_up2};
use crate::weights::{self, motion as keys};
use crate::{Checkpoint, Error};

/// Spectral-normed U-Net with SPADE conditioning on `x = [RGB in [-1, 1], mask, hint]`.
///
/// Encoder: `e1 = conv1(x)`, `e_k = SPADE_k(conv_k(LReLU_0.2(e_{k-1})), x)` for k = 2..7,
/// `e8 = conv8(LReLU(e7))`; 4x4 stride-2 convolutions with 32, 64, 128, 256, 256, 256, 256, 256
/// channels. Decoder: `d = up(ReLU(e8))`, then for k = 1..7 `d_k = SPADE(dconv_k(d))` and
/// `d = ReLU(cat[up(d_k), up(e_{8-k})])`; finally `flow = dconv8(d)` (no norm, no activation).
/// `up` is bilinear x2 (`align_corners = False`) on channels 0-2 and 4.., nearest on channel 3:
/// the official quirk, kept.
///
/// Keys `motion_predictor.{conv1..conv8, dconv1..dconv8, spade_layer*}`.
#[derive(Module, Debug)]
pub struct MotionTranslator {
    /// `conv1..conv8`.
    pub convs: Vec<Conv2d>,
    /// `dconv1..dconv8`.
    pub dconvs: Vec<Conv2d>,
    /// Encoder SPADE layers after conv2..conv7: `spade_layer2_0, 4_0, 8_0, 8_1, 8_2, 8_3`.
    pub enc_spade: Vec<Spade>,
    /// Decoder SPADE layers after dconv1..dconv7: `spade_layer8_4, 8_5, 8_6, 8_7, 4_1, 2_1`,
    /// `spade_layer`.
    pub dec_spade: Vec<Spade>,
}

/// The motion translator's architecture. Its depth (eight levels, so inputs divisible by 256)
/// and its channels in and out (the six-channel `[RGB, mask, hint]`, the two-channel flow) are
/// those of the data; the widths are free.
#[derive(Config, Debug, PartialEq)]
pub struct MotionTranslatorConfig {
    /// The base width (official `num_filters = 32`): level k of the encoder has
    /// `min(2^(k-1), 8) x num_filters` channels.
    #[config(default = 32)]
    pub num_filters: usize,
    /// Hidden channels of every SPADE layer's shared convolution (official `nhidden = 128`).
    #[config(default = 128)]
    pub spade_hidden: usize,
}

impl MotionTranslatorConfig {
    /// The released translator (every official motion checkpoint).
    pub fn official() -> Self {
        Self::new()
    }

    /// The configuration of the translator in `ckpt`: the official one, with the widths its
    /// stored weights show (`conv1`'s outputs, `spade_layer`'s hidden channels).
    pub fn from_checkpoint(ckpt: &Checkpoint) -> Self {
        let mut config = Self::official();
        let rows = |key: String| ckpt.tensors().get(&key).map(|t| t.shape[0]);
        if let Some(nf) = rows(weights::join(&[&keys::conv(1), weights::conv::WEIGHT_ORIG])) {
            config.num_filters = nf;
        }
        if let Some(h) = rows(weights::join(&[
            &keys::spade("spade_layer"),
            weights::spade::SHARED,
            weights::conv::WEIGHT,
        ])) {
            config.spade_hidden = h;
        }
        config
    }

    /// Channels in and out of the eight encoder convolutions, `conv1..conv8`.
    pub fn encoder_channels(&self) -> [usize; 9] {
        let nf = self.num_filters;
        [
            CONDITION_CHANNELS,
            nf,
            2 * nf,
            4 * nf,
            8 * nf,
            8 * nf,
            8 * nf,
            8 * nf,
            8 * nf,
        ]
    }

    /// `(in, out)` of the eight decoder convolutions, `dconv1..dconv8`: each after the first
    /// reads the previous level's output beside the encoder's skip.
    pub fn decoder_channels(&self) -> [(usize, usize); 8] {
        let nf = self.num_filters;
        let out = [
            8 * nf,
            8 * nf,
            8 * nf,
            8 * nf,
            4 * nf,
            2 * nf,
            nf,
            FLOW_CHANNELS,
        ];
        let e = self.encoder_channels();
        std::array::from_fn(|i| {
            let c_in = if i == 0 { e[8] } else { out[i - 1] + e[8 - i] };
            (c_in, out[i])
        })
    }

    /// A new one of this configuration, initialised as PyTorch does from seed 0
    /// ([`Self::init_seeded`] for another).
    pub fn init(&self, device: &Device) -> crate::Result<MotionTranslator> {
        self.init_seeded(0, device)
    }

    /// A new translator, initialised as PyTorch does from `seed` ([`Checkpoint::fresh`]).
    pub fn init_seeded(&self, seed: u64, device: &Device) -> crate::Result<MotionTranslator> {
        self.load_weights(&Checkpoint::fresh(seed, None), device)
    }

    /// `motion_predictor.*` of this configuration from `ckpt` ([`weights::motion`]); keys under
    /// `motion_predictor.` that it does not read are reported in one warning.
    pub fn load_weights(
        &self,
        ckpt: &Checkpoint,
        device: &Device,
    ) -> crate::Result<MotionTranslator> {
        if self.num_filters == 0 || self.spade_hidden == 0 {
            return Err(Error::Architecture {
                network: "motion translator".into(),
                reason: format!("every width must be at least 1: {self:?}"),
            });
        }
        let nf = self.num_filters;
        let enc = self.encoder_channels();
        let convs = (0..8)
            .map(|i| {
                Ok(Conv2d::load(
                    ckpt,
                    &keys::conv(i + 1),
                    [enc[i], enc[i + 1], 4],
                    true,
                    1,
                    device,
                )?
                .with_stride(2))
            })
            .collect::<crate::Result<_>>()?;
        let dconvs = self
            .decoder_channels()
            .iter()
            .enumerate()
            .map(|(i, &(c_in, c_out))| {
                Conv2d::load(ckpt, &keys::dconv(i + 1), [c_in, c_out, 3], true, 1, device)
            })
            .collect::<crate::Result<_>>()?;
        let spade = |table: &[(&str, usize)]| -> crate::Result<Vec<Spade>> {
            table
                .iter()
                .map(|&(name, m)| {
                    Spade::load(ckpt, &keys::spade(name), m * nf, self.spade_hidden, device)
                })
                .collect()
        };
        let enc_spade = spade(&keys::ENCODER_SPADE)?;
        let dec_spade = spade(&keys::DECODER_SPADE)?;
        ckpt.warn_unused_in(&format!("{}.", keys::PREFIX), "the motion translator");
        Ok(MotionTranslator {
            convs,
            dconvs,
            enc_spade,
            dec_spade,
        })
    }
}

/// Channels of the translator's output: the flow's x and y.
const FLOW_CHANNELS: usize = 2;

impl MotionTranslator {
    /// Loads `motion_predictor.*` from a motion checkpoint: its configuration
    /// ([`MotionTranslatorConfig::from_checkpoint`]), then [`MotionTranslatorConfig::load`].
    pub fn load(ckpt: &Checkpoint, device: &Device) -> crate::Result<Self> {
        MotionTranslatorConfig::from_checkpoint(ckpt).load_weights(ckpt, device)
    }

    /// Runs the net and also returns the encoder outputs `e1..e8` (for parity checks).
    ///
    /// # Shapes
    /// `[B, 6, W, W]` (W divisible by 256) `-> ([B, 2, W, W], 8 encoder maps)`
    pub fn forward_with_encoder(&self, x: Tensor<4>) -> crate::Result<(Tensor<4>, Vec<Tensor<4>>)> {
        let [_, c, h, w] = x.dims();
        if c != CONDITION_CHANNELS || h % 256 != 0 || w % 256 != 0 {
            return Err(Error::Input {
                what: "motion translator input".into(),
                got: x.dims().to_vec(),
                expected: "[batch, 6, H, W] with H and W divisible by 256".into(),
            });
        }
        // The conditioning map at each scale, resized once for the encoder's and the
        // decoder's SPADE layers there.
        let mut scales: Vec<([usize; 2], Tensor<4>)> = Vec::new();
        let mut spade = |layer: &Spade, h: Tensor<4>| {
            let [_, _, hh, ww] = h.dims();
            let cond = match scales.iter().find(|(size, _)| *size == [hh, ww]) {
                Some((_, cond)) => cond.clone(),
                None => {
                    let cond = condition(&x, [hh, ww]);
                    scales.push(([hh, ww], cond.clone()));
                    cond
                }
            };
            layer.forward_conditioned(h, cond)
        };
        let mut e = vec![self.convs[0].forward(x.clone())];
        for k in 1..7 {
            let h = self.convs[k].forward(leaky_relu(e[k - 1].clone(), 0.2));
            e.push(spade(&self.enc_spade[k - 1], h));
        }
        e.push(self.convs[7].forward(leaky_relu(e[6].clone(), 0.2)));
        let mut d = up(relu(e[7].clone()));
        for k in 0..7 {
            let dk = spade(&self.dec_spade[k], self.dconvs[k].forward(d));
            let skip = e[6 - k].clone();
            // On the CPU in one pass (bit-identical); elsewhere Burn's operators.
            d = match crate::cpu::up_cat_relu(&[dk.clone(), skip.clone()]) {
                Some(d) => d,
                None => relu(Tensor::cat(vec![up(dk), up(skip)], 1)),
            };
        }
        Ok((self.dconvs[7].forward(d), e))
    }

    /// The refined flow, pixels per frame at the input's resolution.
    pub fn forward(&self, x: Tensor<4>) -> crate::Result<Tensor<4>> {
        Ok(self.forward_with_encoder(x)?.0)
    }
}

/// The official decoder upsampling: bilinear x2 on channels 0-2 and 4.., nearest on channel 3.
fn up(x: Tensor<4>) -> Tensor<4> {
    let c = x.dims()[1];
    let mut parts = vec![bilinear_up2(x.clone().narrow(1, 0, 3.min(c)))];
    if c > 3 {
        parts.push(nearest_up2(x.clone().narrow(1, 3, 1)));
    }
    if c > 4 {
        parts.push(bilinear_up2(x.narrow(1, 4, c - 4)));
    }
    Tensor::cat(parts, 1)
}
