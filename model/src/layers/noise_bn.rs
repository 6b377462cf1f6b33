//! NoiseBN (`normalization.py: LinearNoiseLayer` / `PartialLinearNoiseLayer`, from BigGAN):
//! batch norm whose gain and bias are predicted from a noise vector z ~ N(0, I_20).

use burn::module::{Param, RunningState};
use burn::prelude::*;

use super::SpectralNorm;
use crate::noise;
use crate::weights::{conv, join, noise_bn as keys};
use crate::{Checkpoint, Result};

/// The size of the noise vector.
pub const NOISE_SIZE: usize = 20;
/// The epsilon of the official batch norm.
const EPS: f64 = 1e-5;
/// The momentum of the stored statistics.
const MOMENTUM: f32 = 0.1;

/// A spectral-normed `Linear(20 -> C, bias = False)` (keys `weight_orig`, `weight_u`, `weight_v`).
#[derive(Module, Debug)]
pub struct NoiseLinear {
    /// `[C, 20]`.
    pub weight: Param<Tensor<2>>,
    /// Its spectral norm.
    pub spectral: SpectralNorm,
}

impl NoiseLinear {
    fn load(ckpt: &Checkpoint, prefix: &str, channels: usize, device: &Device) -> Result<Self> {
        Ok(Self {
            weight: ckpt.param(
                &join(&[prefix, conv::WEIGHT_ORIG]),
                [channels, NOISE_SIZE],
                device,
            )?,
            spectral: SpectralNorm::load(ckpt, prefix, channels, NOISE_SIZE, device)?,
        })
    }

    /// `[B, 20] -> [B, C]`.
    fn forward(&self, z: Tensor<2>) -> Tensor<2> {
        z.matmul(self.spectral.normalize(self.weight.val()).transpose())
    }
}

/// Batch norm with noise-conditioned gain and bias:
/// `y = x s g - (mean s g - b)` with `s = 1 / sqrt(var + 1e-5)`, `g = 1 + gain(z)`,
/// `b = bias(z)`.
///
/// Training mode (autodiff device): mean and variance of the batch (`E[x^2] - E[x]^2` over
/// batch and pixels; the partial variant divides the sums by the mask's sum + 1e-5, as
/// `partial_manual_bn`), stored statistics updated with momentum 0.1, z drawn from
/// [`noise`] per sample. Eval: stored statistics and z = 0, i.e. `g = 1`, `b = 0`.
#[derive(Module, Debug)]
pub struct NoiseBn {
    /// `gain` (`prefix.gain`).
    pub gain: NoiseLinear,
    /// `bias` (`prefix.bias`).
    pub bias: NoiseLinear,
    /// `[C]`, key `<bn>.stored_mean`.
    pub stored_mean: RunningState<Tensor<1>>,
    /// `[C]`, key `<bn>.stored_var`.
    pub stored_var: RunningState<Tensor<1>>,
}

impl NoiseBn {
    /// Loads the NoiseBN at `prefix` (`prefix.bn.*`, `prefix.gain.*`, `prefix.bias.*`).
    pub fn load(ckpt: &Checkpoint, prefix: &str, channels: usize, device: &Device) -> Result<Self> {
        Self::load_stats(ckpt, prefix, keys::BN, channels, device)
    }

    /// The partial NoiseBN of the decoders (`prefix.pbn.*`).
    pub fn load_partial(
        ckpt: &Checkpoint,
        prefix: &str,
        channels: usize,
        device: &Device,
    ) -> Result<Self> {
        Self::load_stats(ckpt, prefix, keys::PARTIAL_BN, channels, device)
    }

    fn load_stats(
        ckpt: &Checkpoint,
        prefix: &str,
        bn: &str,
        channels: usize,
        device: &Device,
    ) -> Result<Self> {
        ckpt.mark_used(&join(&[prefix, bn, keys::ACCUMULATION_COUNTER]));
        Ok(Self {
            gain: NoiseLinear::load(ckpt, &join(&[prefix, keys::GAIN]), channels, device)?,
            bias: NoiseLinear::load(ckpt, &join(&[prefix, keys::BIAS]), channels, device)?,
            stored_mean: ckpt.running(
                &join(&[prefix, bn, keys::STORED_MEAN]),
                [channels],
                device,
            )?,
            stored_var: ckpt.running(&join(&[prefix, bn, keys::STORED_VAR]), [channels], device)?,
        })
    }

    /// Channels.
    pub fn channels(&self) -> usize {
        self.stored_mean.value().dims()[0]
    }

    /// # Shapes
    /// `[batch, C, height, width] -> same`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.forward_masked(x, None)
    }

    /// `relu(self.forward(x))`, one fused pass in eval on the CPU.
    ///
    /// # Shapes
    /// `[batch, C, height, width] -> same`
    pub fn forward_relu(&self, x: Tensor<4>) -> Tensor<4> {
        self.forward_masked_relu(x, None)
    }

    /// `relu(self.forward_masked(x, mask))`, one fused pass in eval on the CPU.
    pub fn forward_masked_relu(&self, x: Tensor<4>, mask: Option<&Tensor<4>>) -> Tensor<4> {
        self.normalise(x, mask, true)
    }

    /// The partial batch norm: in training the statistics are sums over the batch and pixels
    /// divided by the mask's sum + 1e-5 (`mask` `[B, C or 1, H, W]`, `channels` it stands for
    /// on each of its channels); in eval the same as [`NoiseBn::forward`].
    pub fn forward_masked(&self, x: Tensor<4>, mask: Option<&Tensor<4>>) -> Tensor<4> {
        self.normalise(x, mask, false)
    }

    /// [`Self::forward_masked`], followed by a ReLU when `relu`. In eval the stored statistics
    /// as one per-channel `x * scale + shift` pass, `scale = 1 / sqrt(var + eps)`,
    /// `shift = -mean scale`.
    fn normalise(&self, x: Tensor<4>, mask: Option<&Tensor<4>>, relu: bool) -> Tensor<4> {
        let [b, c, _, _] = x.dims();
        let device = x.device();
        if !device.is_autodiff() {
            let scale = (self.stored_var.value() + EPS).sqrt().recip();
            let shift = -(self.stored_mean.value() * scale.clone());
            return crate::cpu::channel_affine(x, scale, shift, relu);
        }
        let z = noise::sample([b, NOISE_SIZE], &device);
        let gain = self.gain.forward(z.clone()) + 1.0;
        let bias = self.bias.forward(z);
        if let Some((y, mean, var)) = crate::cpu::noise_bn(&x, &gain, &bias, mask, relu) {
            let stat = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [c]), &device);
            self.update_stored(stat(mean), stat(var));
            return y;
        }
        let (mean, mean_sq) = match mask {
            None => (
                x.clone().mean_dims(&[0, 2, 3]),
                x.clone().powi_scalar(2).mean_dims(&[0, 2, 3]),
            ),
            Some(m) => {
                let count = m.clone().sum_dims(&[0, 2, 3]) + EPS;
                (
                    x.clone().sum_dims(&[0, 2, 3]) / count.clone(),
                    x.clone().powi_scalar(2).sum_dims(&[0, 2, 3]) / count,
                )
            }
        };
        let var = mean_sq - mean.clone().powi_scalar(2);
        self.update_stored(
            mean.clone().detach().reshape([c]),
            var.clone().detach().reshape([c]),
        );
        let (gain, bias) = (gain.reshape([b, c, 1, 1]), bias.reshape([b, c, 1, 1]));
        let scale = (var + EPS).sqrt().recip() * gain;
        let shift = mean * scale.clone() - bias;
        let y = x * scale - shift;
        if relu {
            burn::tensor::activation::relu(y)
        } else {
            y
        }
    }

    /// The stored statistics moved towards a batch's by the momentum.
    fn update_stored(&self, mean: Tensor<1>, var: Tensor<1>) {
        let keep = 1.0 - MOMENTUM;
        self.stored_mean
            .update(self.stored_mean.value_sync() * keep + mean * MOMENTUM);
        self.stored_var
            .update(self.stored_var.value_sync() * keep + var * MOMENTUM);
    }
}
