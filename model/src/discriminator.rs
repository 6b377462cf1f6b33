//! The multiscale patch discriminator of the official GAN loss (`discriminators.py:
//! MultiscaleDiscriminator` with `NLayerDiscriminator`, pix2pixHD / SPADE), the hinge loss and
//! the feature-matching loss (`gan_loss.py`).

use burn::prelude::*;
use burn::tensor::activation::leaky_relu;
use burn::tensor::module::avg_pool2d;
use burn::tensor::ops::AvgPoolOptions;

use crate::layers::{Conv2d, instance_norm};
use crate::weights::discriminator as keys;
use crate::{Checkpoint, Error};

/// The official key prefix (`BaseModel.netD` -> `DiscriminatorLoss.netD` -> `BaseDiscriminator.netD`).
pub const DISCRIMINATOR_PREFIX: &str = keys::PREFIX;

/// The multiscale discriminator's architecture (the official options `output_nc`, `ndf`,
/// `n_layers_D`, `num_D`; `norm_D = spectralinstance` and the 4x4 kernels are fixed).
#[derive(Config, Debug, PartialEq)]
pub struct DiscriminatorConfig {
    /// Channels of what it judges (`output_nc`): 3 for images, 2 for the motion
    /// translator's flows.
    #[config(default = 3)]
    pub channels: usize,
    /// Width of the first layer (`ndf`); each next layer doubles it, up to 512.
    #[config(default = 64)]
    pub ndf: usize,
    /// Normalised layers after the first (`n_layers_D`); the last of them keeps the resolution.
    #[config(default = 4)]
    pub n_layers: usize,
    /// Scales (`num_D`), each on the previous one's input downsampled by 2.
    #[config(default = 2)]
    pub num_scales: usize,
}

impl DiscriminatorConfig {
    /// The official image discriminator.
    pub fn official() -> Self {
        Self::new()
    }

    /// The official discriminator with the numbers the options give (`output_nc`, `ndf`,
    /// `n_layers_D`, `num_D`, where present).
    pub fn from_checkpoint(ckpt: &Checkpoint) -> Self {
        let o = |k: &str, default: usize| ckpt.option_usize(k).unwrap_or(default);
        let d = Self::official();
        Self {
            channels: o("output_nc", d.channels),
            ndf: o("ndf", d.ndf),
            n_layers: o("n_layers_D", d.n_layers),
            num_scales: o("num_D", d.num_scales),
        }
    }

    /// `(in, out, stride)` of each scale's `n_layers + 1` convolutions: `C -> ndf /2`, then
    /// `nf_prev -> min(2 nf_prev, 512)` with stride 2 except the last normalised one (1),
    /// then `-> 1` (the patch logit, stride 1), as `NLayerDiscriminator`.
    pub fn layers(&self) -> Vec<(usize, usize, usize)> {
        let mut layers = vec![(self.channels, self.ndf, 2)];
        let mut nf = self.ndf;
        for n in 1..self.n_layers {
            let prev = nf;
            nf = (nf * 2).min(512);
            layers.push((prev, nf, if n == self.n_layers - 1 { 1 } else { 2 }));
        }
        layers.push((nf, 1, 1));
        layers
    }

    /// A new one of this configuration, initialised as PyTorch does from seed 0
    /// ([`Self::init_seeded`] for another).
    pub fn init(&self, device: &Device) -> crate::Result<Discriminator> {
        self.init_seeded(0, device)
    }

    /// A new discriminator, initialised as PyTorch does from `seed` ([`Checkpoint::fresh`]).
    pub fn init_seeded(&self, seed: u64, device: &Device) -> crate::Result<Discriminator> {
        self.load_weights(&Checkpoint::fresh(seed, None), device)
    }

    /// `netD.netD.netD.discriminator_{i}.*` of this configuration from `ckpt`
    /// ([`crate::weights::discriminator`]); unread keys under the prefix are reported in one
    /// warning.
    pub fn load_weights(&self, ckpt: &Checkpoint, device: &Device) -> crate::Result<Discriminator> {
        if self.channels == 0 || self.ndf == 0 || self.n_layers == 0 || self.num_scales == 0 {
            return Err(Error::Architecture {
                network: "discriminator".into(),
                reason: format!("every count must be at least 1: {self:?}"),
            });
        }
        let scales = (0..self.num_scales)
            .map(|i| PatchDiscriminator::load_layers(ckpt, &keys::scale(i), &self.layers(), device))
            .collect::<crate::Result<_>>()?;
        ckpt.warn_unused_in(&format!("{DISCRIMINATOR_PREFIX}."), "the discriminator");
        Ok(Discriminator { scales })
    }
}

/// One patch discriminator (`NLayerDiscriminator`, officially `n_layers_D = 4`, `ndf = 64`,
/// `norm_D = spectralinstance`): `Conv4x4/2(C -> 64)` + LReLU(0.2) (C = `output_nc`: 3 for
/// images, 2 for the motion translator's flows); three spectral-normed `Conv4x4` (no bias) +
/// instance norm + LReLU: `64 -> 128 /2`, `128 -> 256 /2`, `256 -> 512 /1`; `Conv4x4(512 -> 1)`.
/// Padding 2. Other sizes: [`DiscriminatorConfig::layers`].
///
/// Keys `model0.0`, `model{1,2,3}.0.0`, `model4.0` ([`crate::weights::discriminator::layer`]).
#[derive(Module, Debug)]
pub struct PatchDiscriminator {
    /// The convolutions.
    pub convs: Vec<Conv2d>,
}

impl PatchDiscriminator {
    /// Loads the official discriminator of `channels`-channel inputs at `prefix` (e.g.
    /// `netD.netD.netD.discriminator_0`).
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        channels: usize,
        device: &Device,
    ) -> crate::Result<Self> {
        let layers = DiscriminatorConfig::official()
            .with_channels(channels)
            .layers();
        Self::load_layers(ckpt, prefix, &layers, device)
    }

    /// Loads the discriminator at `prefix` whose convolutions are `layers` (`(in, out,
    /// stride)`, as [`DiscriminatorConfig::layers`]): the first and the last plain with bias,
    /// the others spectral-normed without.
    pub fn load_layers(
        ckpt: &Checkpoint,
        prefix: &str,
        layers: &[(usize, usize, usize)],
        device: &Device,
    ) -> crate::Result<Self> {
        let last = layers.len() - 1;
        let convs = layers
            .iter()
            .enumerate()
            .map(|(n, &(c_in, c_out, stride))| {
                let key = crate::weights::join(&[prefix, &keys::layer(n, last)]);
                let conv = if n == 0 || n == last {
                    Conv2d::load_plain(ckpt, &key, [c_in, c_out, 4], 2, device)?
                } else {
                    Conv2d::load(ckpt, &key, [c_in, c_out, 4], false, 2, device)?
                };
                Ok(conv.with_stride(stride))
            })
            .collect::<crate::Result<_>>()?;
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
    /// with [`Checkpoint::fresh`]): [`DiscriminatorConfig::official`].
    pub fn load(ckpt: &Checkpoint, device: &Device) -> crate::Result<Self> {
        DiscriminatorConfig::official().load_weights(ckpt, device)
    }

    /// [`Discriminator::load`] for `channels`-channel inputs (2: the motion translator's).
    pub fn load_channels(
        ckpt: &Checkpoint,
        channels: usize,
        device: &Device,
    ) -> crate::Result<Self> {
        DiscriminatorConfig::official()
            .with_channels(channels)
            .load_weights(ckpt, device)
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
