//! The loss terms of the official training (`synthesis.py`, `gan_loss.py`,
//! `animating_softmax_splating_2layers_alpha_seperate.py`).

use burn::prelude::*;
use model::{LpipsAlex, PerceptualConfig, Vgg19};

/// Mean absolute difference.
pub fn l1(a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
    (a - b).abs().mean()
}

/// The end-point error of two flows `[B, 2, H, W]`: the mean over pixels of `|a - b|_2`
/// (`torch.norm(a - b, 2, 1).mean()`). A `1e-12` under the root keeps the gradient finite (0)
/// where the flows agree exactly, as PyTorch's norm backward does.
pub fn end_point_error(a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
    ((a - b).powi_scalar(2).sum_dim(1) + 1e-12).sqrt().mean()
}

/// The official "smooth L1", elementwise: `|d| + gamma (2 sigmoid(5 |d|) - 1)`.
pub fn smooth_l1(a: Tensor<4>, b: Tensor<4>, gamma: f32) -> Tensor<4> {
    let t = (a - b).abs();
    t.clone() + (burn::tensor::activation::sigmoid(t * 5.0) * 2.0 - 1.0) * gamma
}

/// `mean |x[.., :, 1:] - x[.., :, :-1]| + mean |x[.., 1:, :] - x[.., :-1, :]|`.
pub fn total_variation(x: Tensor<4>) -> Tensor<1> {
    let [_, _, h, w] = x.dims();
    let dx = (x.clone().narrow(3, 0, w - 1) - x.clone().narrow(3, 1, w - 1))
        .abs()
        .mean();
    let dy = (x.clone().narrow(2, 0, h - 1) - x.narrow(2, 1, h - 1))
        .abs()
        .mean();
    dx + dy
}

/// The frozen feature network of the perceptual term.
#[derive(Clone, Debug)]
pub enum Perceptual {
    /// The official VGG19 slices.
    Vgg(Box<Vgg19>),
    /// LPIPS AlexNet's five taps (a documented deviation).
    Alex(Box<LpipsAlex>),
}

impl Perceptual {
    /// The network on `device` (a data-parallel replica's copy).
    pub fn fork(self, device: &Device) -> Self {
        match self {
            Self::Vgg(v) => Self::Vgg(Box::new(v.fork(device))),
            Self::Alex(a) => Self::Alex(Box::new(a.fork(device))),
        }
    }

    /// `sum_i w_i L1(f_i(pred), f_i(target))` with the official weights (1/32 .. 1) on images
    /// in [-1, 1].
    pub fn distance(&self, pred: Tensor<4>, target: Tensor<4>) -> Tensor<1> {
        let (p, t) = match self {
            Self::Vgg(v) => (v.forward(pred), v.forward(target.detach())),
            Self::Alex(a) => (a.taps(pred), a.taps(target.detach())),
        };
        PerceptualConfig::official().distance(&p, &t)
    }
}
