//! The VGG19 feature slices of the official perceptual loss (`architectures.py: VGG19`,
//! `synthesis.py: PerceptualLoss`).

use burn::prelude::*;
use burn::tensor::activation::relu;

use crate::layers::Conv2d;
use crate::weights::vgg as keys;
use crate::{Checkpoint, Error};

/// torchvision `vgg19().features` indices of the 16 convolutions, their widths, and the slice
/// (1..=5) each belongs to. Slices end at relu1_1, relu2_1, relu3_1, relu4_1, relu5_1.
const CONVS: [(usize, usize, usize, usize); 13] = [
    (0, 3, 64, 1),
    (2, 64, 64, 2),
    (5, 64, 128, 2),
    (7, 128, 128, 3),
    (10, 128, 256, 3),
    (12, 256, 256, 4),
    (14, 256, 256, 4),
    (16, 256, 256, 4),
    (19, 256, 512, 4),
    (21, 512, 512, 5),
    (23, 512, 512, 5),
    (25, 512, 512, 5),
    (28, 512, 512, 5),
];

/// Where the perceptual loss keeps its VGG19 in an official checkpoint.
pub const VGG_PREFIX: &str = keys::OFFICIAL_PREFIX;

/// The official layer weights of the perceptual loss, slice 1 to 5.
pub const PERCEPTUAL_WEIGHTS: [f32; 5] = [1.0 / 32.0, 1.0 / 16.0, 1.0 / 8.0, 1.0 / 4.0, 1.0];

/// The perceptual loss (`synthesis.py: PerceptualLoss`): VGG19 (torchvision's layout, up to
/// relu5_1, frozen) and the weights of its five slices.
#[derive(Config, Debug, PartialEq)]
pub struct PerceptualConfig {
    /// The weight of each slice's L1 distance, relu1_1 .. relu5_1.
    #[config(default = "PERCEPTUAL_WEIGHTS")]
    pub layer_weights: [f32; 5],
}

impl PerceptualConfig {
    /// The official perceptual loss.
    pub fn official() -> Self {
        Self::new()
    }

    /// A new one of this configuration, initialised as PyTorch does from seed 0
    /// ([`Self::init_seeded`] for another).
    pub fn init(&self, device: &Device) -> crate::Result<Vgg19> {
        self.init_seeded(0, device)
    }

    /// A VGG19 with PyTorch's default initialisation from `seed`: the official loss's cost
    /// without its meaning (timing and smoke runs only).
    pub fn init_seeded(&self, seed: u64, device: &Device) -> crate::Result<Vgg19> {
        Vgg19::random(seed, device)
    }

    /// The VGG19 of `ckpt` (official or torchvision keys, see [`Vgg19::load`]).
    pub fn load_weights(&self, ckpt: &Checkpoint, device: &Device) -> crate::Result<Vgg19> {
        Vgg19::load(ckpt, device)
    }

    /// `sum_i w_i L1(pred_i, target_i)` over the slices' outputs ([`Vgg19::forward`]).
    pub fn distance(&self, pred: &[Tensor<4>], target: &[Tensor<4>]) -> Tensor<1> {
        perceptual_distance(pred, target, &self.layer_weights)
    }
}

/// VGG19 up to relu5_1 (frozen in training).
#[derive(Module, Debug)]
pub struct Vgg19 {
    /// The 13 convolutions (3x3, padding 1), in order.
    pub convs: Vec<Conv2d>,
}

impl Vgg19 {
    /// Loads from an official checkpoint's `loss_function.losses.1.model.slice{s}.{i}.*` keys or
    /// from a torchvision `vgg19` state dict (`features.{i}.*`).
    pub fn load(ckpt: &Checkpoint, device: &Device) -> crate::Result<Self> {
        let official = ckpt.keys().any(|k| k.starts_with(VGG_PREFIX));
        if !official && !ckpt.contains("features.0.weight") {
            return Err(Error::Checkpoint {
                path: ckpt.path().to_path_buf(),
                reason: format!(
                    "holds no VGG19 (neither '{VGG_PREFIX}.slice*' nor torchvision 'features.*' keys)"
                ),
            });
        }
        Self::from_keys(ckpt, official, device)
    }

    /// VGG19 with PyTorch's default initialisation (`U(-1/sqrt(fan_in), 1/sqrt(fan_in))`) from
    /// `seed`: the official perceptual loss's cost without its meaning (timing runs only).
    pub fn random(seed: u64, device: &Device) -> crate::Result<Self> {
        Self::from_keys(&Checkpoint::fresh(seed, None), false, device)
    }

    /// The convolutions under the official (`slice{s}.{i}`) or torchvision (`features.{i}`) keys.
    fn from_keys(ckpt: &Checkpoint, official: bool, device: &Device) -> crate::Result<Self> {
        let convs = CONVS
            .iter()
            .map(|&(i, c_in, c_out, slice)| {
                let key = if official {
                    keys::official(slice, i)
                } else {
                    keys::torchvision(i)
                };
                Conv2d::load_plain(ckpt, &key, [c_in, c_out, 3], 1, device)
            })
            .collect::<crate::Result<_>>()?;
        Ok(Self { convs })
    }

    /// The outputs of the five slices (relu1_1 .. relu5_1).
    ///
    /// # Shapes
    /// `[B, 3, H, W]` (the official loss feeds images in [-1, 1] unnormalised) `-> 5 tensors`
    pub fn forward(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let mut outs = Vec::with_capacity(5);
        let mut x = x;
        let mut slice = 1;
        for (&(i, _, _, s), conv) in CONVS.iter().zip(&self.convs) {
            if s != slice {
                outs.push(x.clone());
                slice = s;
            }
            if matches!(i, 5 | 10 | 19 | 28) {
                x = crate::cpu::max_pool2d(x, 2, 2, 0);
            }
            x = relu(conv.forward(x));
        }
        outs.push(x);
        outs
    }
}

/// `sum_i w_i L1(f_i(pred), f_i(target))` over feature taps (mean absolute difference per tap).
pub fn perceptual_distance(pred: &[Tensor<4>], target: &[Tensor<4>], weights: &[f32]) -> Tensor<1> {
    pred.iter()
        .zip(target)
        .zip(weights)
        .map(|((p, t), &w)| (p.clone() - t.clone()).abs().mean() * w)
        .reduce(|a, b| a + b)
        .expect("at least one tap")
}
