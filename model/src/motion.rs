//! The motion translator `SPADEUnet4MaskMotion` (`architectures.py`, num_filters = 32), which
//! refines a hint-derived motion into a natural flow.

use burn::prelude::*;
use burn::tensor::activation::{leaky_relu, relu};

use crate::layers::{Conv2d, Spade, bilinear_up2, nearest_up2};
use crate::{Checkpoint, Error, Result};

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

const NF: usize = 32;

impl MotionTranslator {
    /// Loads `motion_predictor.*` from an official motion checkpoint.
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        let p = "motion_predictor";
        let enc = [
            6,
            NF,
            2 * NF,
            4 * NF,
            8 * NF,
            8 * NF,
            8 * NF,
            8 * NF,
            8 * NF,
        ];
        let convs = (0..8)
            .map(|i| {
                Ok(Conv2d::load(
                    ckpt,
                    &format!("{p}.conv{}", i + 1),
                    [enc[i], enc[i + 1], 4],
                    true,
                    1,
                    device,
                )?
                .with_stride(2))
            })
            .collect::<Result<_>>()?;
        let dec_in = [
            8 * NF,
            16 * NF,
            16 * NF,
            16 * NF,
            16 * NF,
            8 * NF,
            4 * NF,
            2 * NF,
        ];
        let dec_out = [8 * NF, 8 * NF, 8 * NF, 8 * NF, 4 * NF, 2 * NF, NF, 2];
        let dconvs = (0..8)
            .map(|i| {
                Conv2d::load(
                    ckpt,
                    &format!("{p}.dconv{}", i + 1),
                    [dec_in[i], dec_out[i], 3],
                    true,
                    1,
                    device,
                )
            })
            .collect::<Result<_>>()?;
        let enc_names = [
            ("2_0", 2),
            ("4_0", 4),
            ("8_0", 8),
            ("8_1", 8),
            ("8_2", 8),
            ("8_3", 8),
        ];
        let enc_spade = enc_names
            .iter()
            .map(|(n, m)| Spade::load(ckpt, &format!("{p}.spade_layer{n}"), m * NF, device))
            .collect::<Result<_>>()?;
        let dec_names = [
            ("8_4", 8),
            ("8_5", 8),
            ("8_6", 8),
            ("8_7", 8),
            ("4_1", 4),
            ("2_1", 2),
            ("", 1),
        ];
        let dec_spade = dec_names
            .iter()
            .map(|(n, m)| Spade::load(ckpt, &format!("{p}.spade_layer{n}"), m * NF, device))
            .collect::<Result<_>>()?;
        ckpt.warn_unused_in(&format!("{p}."), "the motion translator");
        Ok(Self {
            convs,
            dconvs,
            enc_spade,
            dec_spade,
        })
    }

    /// Runs the net and also returns the encoder outputs `e1..e8` (for parity checks).
    ///
    /// # Shapes
    /// `[B, 6, W, W]` (W divisible by 256) `-> ([B, 2, W, W], 8 encoder maps)`
    pub fn forward_with_encoder(&self, x: Tensor<4>) -> Result<(Tensor<4>, Vec<Tensor<4>>)> {
        let [_, c, h, w] = x.dims();
        if c != 6 || h % 256 != 0 || w % 256 != 0 {
            return Err(Error::Input {
                what: "motion translator input".into(),
                got: x.dims().to_vec(),
                expected: "[batch, 6, H, W] with H and W divisible by 256".into(),
            });
        }
        let mut e = vec![self.convs[0].forward(x.clone())];
        for k in 1..7 {
            let h = self.convs[k].forward(leaky_relu(e[k - 1].clone(), 0.2));
            e.push(self.enc_spade[k - 1].forward(h, &x));
        }
        e.push(self.convs[7].forward(leaky_relu(e[6].clone(), 0.2)));
        let mut d = up(relu(e[7].clone()));
        for k in 0..7 {
            let dk = self.dec_spade[k].forward(self.dconvs[k].forward(d), &x);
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
    pub fn forward(&self, x: Tensor<4>) -> Result<Tensor<4>> {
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
