//! The multiscale patch discriminator of the official GAN loss (`discriminators.py:
//! MultiscaleDiscriminator` with `NLayerDiscriminator`, pix2pixHD / SPADE), the hinge loss and
//! the feature-matching loss (`gan_loss.py`).

use burn::prelude::*;
use burn::tensor::activation::leaky_relu;
use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::AvgPoolOptions;

use crate::layers::{Conv2d, instance_norm};
use crate::{Checkpoint, Result};

/// The official key prefix (`BaseModel.netD` -> `DiscriminatorLoss.netD` -> `BaseDiscriminator.netD`).
pub const DISCRIMINATOR_PREFIX: &str = "netD.netD.netD";

/// One patch discriminator (`n_layers_D = 4`, `ndf = 64`, `norm_D = spectralinstance`):
/// `Conv4x4/2(C -> 64)` + LReLU(0.2) (C = `output_nc`: 3 for images, 2 for the motion
/// translator's flows); three spectral-normed `Conv4x4` (no bias) + instance norm
/// + LReLU: `64 -> 128 /2`, `128 -> 256 /2`, `256 -> 512 /1`; `Conv4x4(512 -> 1)`. Padding 2.
///
/// Keys `model0.0`, `model{1,2,3}.0.0`, `model4.0`.
#[derive(Module, Debug)]
pub struct PatchDiscriminator {
    /// The five convolutions.
    pub convs: Vec<Conv2d>,
}

impl PatchDiscriminator {
    /// Loads the discriminator of `channels`-channel inputs at `prefix` (e.g.
    /// `netD.netD.netD.discriminator_0`).
    pub fn load(ckpt: &Checkpoint, prefix: &str, channels: usize, device: &Device) -> Result<Self> {
        let mut convs = vec![
            Conv2d::load_plain(
                ckpt,
                &format!("{prefix}.model0.0"),
                [channels, 64, 4],
                2,
                device,
            )?
            .with_stride(2),
        ];
        for (n, (c_in, c_out, stride)) in [(64, 128, 2), (128, 256, 2), (256, 512, 1)]
            .into_iter()
            .enumerate()
        {
            convs.push(
                Conv2d::load(
                    ckpt,
                    &format!("{prefix}.model{}.0.0", n + 1),
                    [c_in, c_out, 4],
                    false,
                    2,
                    device,
                )?
                .with_stride(stride),
            );
        }
        convs.push(Conv2d::load_plain(
            ckpt,
            &format!("{prefix}.model4.0"),
            [512, 1, 4],
            2,
            device,
        )?);
        Ok(Self { convs })
    }

    /// The output of every layer; the last is the patch logit map.
    ///
    /// # Shapes
    /// `[B, C, H, W]` (images in [-1, 1] or flows) `-> 5 x [B, C_i, H_i, W_i]`
    pub fn forward(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let [out] = self.forward_all([x]);
        out
    }

    /// [`Self::forward`] of several inputs through the same effective weights (in training
    /// mode one power iteration for all, as the official `discriminate` batches fake and real;
    /// instance norm is per item, so the outputs are those of the batched pass).
    ///
    /// # Shapes
    /// `[B, C, H, W]` each -> as [`Self::forward`], per input
    pub fn forward_all<const N: usize>(&self, xs: [Tensor<4>; N]) -> [Vec<Tensor<4>>; N] {
        let weights: Vec<Tensor<4>> = self.convs.iter().map(Conv2d::effective_weight).collect();
        xs.map(|x| self.forward_with(x, &weights))
    }

    fn forward_with(&self, x: Tensor<4>, weights: &[Tensor<4>]) -> Vec<Tensor<4>> {
        let last = self.convs.len() - 1;
        let mut outs = Vec::with_capacity(self.convs.len());
        let mut x = x;
        for (i, (conv, w)) in self.convs.iter().zip(weights).enumerate() {
            x = conv.forward_with(x, w.clone());
            if i > 0 && i < last {
                x = instance_norm(x);
            }
            if i < last {
                x = leaky_relu(x, 0.2);
            }
            outs.push(x.clone());
        }
        outs
    }
}

/// Two [`PatchDiscriminator`]s, the second on the image downsampled by
/// `AvgPool2d(3, 2, 1, count_include_pad = False)`.
#[derive(Module, Debug)]
pub struct Discriminator {
    /// `discriminator_0`, `discriminator_1`.
    pub scales: Vec<PatchDiscriminator>,
}

impl Discriminator {
    /// Loads the image discriminator `netD.netD.netD.discriminator_{0,1}.*` (or creates it
    /// with [`Checkpoint::fresh`]).
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        Self::load_channels(ckpt, 3, device)
    }

    /// [`Discriminator::load`] for `channels`-channel inputs (2: the motion translator's).
    pub fn load_channels(ckpt: &Checkpoint, channels: usize, device: &Device) -> Result<Self> {
        let scales = (0..2)
            .map(|i| {
                PatchDiscriminator::load(
                    ckpt,
                    &format!("{DISCRIMINATOR_PREFIX}.discriminator_{i}"),
                    channels,
                    device,
                )
            })
            .collect::<Result<_>>()?;
        ckpt.warn_unused_in(&format!("{DISCRIMINATOR_PREFIX}."), "the discriminator");
        Ok(Self { scales })
    }

    /// Every layer's output at every scale.
    pub fn forward(&self, x: Tensor<4>) -> Vec<Vec<Tensor<4>>> {
        let [out] = self.forward_all([x]);
        out
    }

    /// The official `discriminate(fake, real)`: both through the same weights, in training
    /// mode with one power iteration per spectral-normed layer for the pair (the official code
    /// concatenates them into one batch; this runs them one after the other, so that the fake
    /// alone carries a graph to its input and the real none when the weights are constants).
    ///
    /// # Shapes
    /// `[B, C, H, W]` each -> `(fake, real)`, each as [`Self::forward`]
    pub fn discriminate(
        &self,
        fake: Tensor<4>,
        real: Tensor<4>,
    ) -> (Vec<Vec<Tensor<4>>>, Vec<Vec<Tensor<4>>>) {
        let [fake, real] = self.forward_all([fake, real]);
        (fake, real)
    }

    /// Every scale's outputs for each input, every scale's weights shared by the inputs.
    fn forward_all<const N: usize>(&self, xs: [Tensor<4>; N]) -> [Vec<Vec<Tensor<4>>>; N] {
        let mut xs = xs;
        let mut outs: [Vec<Vec<Tensor<4>>>; N] = std::array::from_fn(|_| Vec::new());
        for (i, d) in self.scales.iter().enumerate() {
            for (out, o) in outs.iter_mut().zip(d.forward_all(xs.clone())) {
                out.push(o);
            }
            if i + 1 < self.scales.len() {
                xs = xs.map(downsample);
            }
        }
        outs
    }
}

/// The input of the next scale: `AvgPool2d(3, 2, 1, count_include_pad = False)`.
fn downsample(x: Tensor<4>) -> Tensor<4> {
    avg_pool2d(
        x,
        AvgPoolOptions::new([3, 3])
            .with_stride([2, 2])
            .with_padding([1, 1])
            .with_count_include_pad(false),
    )
}

/// The discriminator's hinge loss: the mean over scales of
/// `mean(relu(1 - D(real))) + mean(relu(1 + D(fake)))`, as the official `D_real + D_Fake`.
pub fn hinge_discriminator_loss(fake: &[Vec<Tensor<4>>], real: &[Vec<Tensor<4>>]) -> Tensor<1> {
    let n = fake.len() as f32;
    let mut total: Option<Tensor<1>> = None;
    for (f, r) in fake.iter().zip(real) {
        let f = f.last().expect("a logit map").clone();
        let r = r.last().expect("a logit map").clone();
        let term = (-r + 1.0).clamp_min(0.0).mean() + (f + 1.0).clamp_min(0.0).mean();
        total = Some(match total {
            Some(t) => t + term,
            None => term,
        });
    }
    total.expect("at least one scale") / n
}

/// The generator's hinge loss `-mean(D(fake))`, averaged over scales.
pub fn hinge_generator_loss(fake: &[Vec<Tensor<4>>]) -> Tensor<1> {
    let n = fake.len() as f32;
    fake.iter()
        .map(|f| -f.last().expect("a logit map").clone().mean())
        .reduce(|a, b| a + b)
        .expect("at least one scale")
        / n
}

/// Feature matching: `sum over scales and intermediate layers of L1(fake_j, real_j) * lambda / n_scales`
/// (the real features are detached; the logit maps are not compared).
pub fn feature_matching_loss(
    fake: &[Vec<Tensor<4>>],
    real: &[Vec<Tensor<4>>],
    lambda: f32,
) -> Tensor<1> {
    let n = fake.len() as f32;
    let mut total: Option<Tensor<1>> = None;
    for (f, r) in fake.iter().zip(real) {
        for (fj, rj) in f.iter().zip(r).take(f.len() - 1) {
            let term = (fj.clone() - rj.clone().detach()).abs().mean() * (lambda / n);
            total = Some(match total {
                Some(t) => t + term,
                None => term,
            });
        }
    }
    total.expect("intermediate layers")
}
