//! NoiseBN (`normalization.py: LinearNoiseLayer` with `bn_noise_misc`) in eval mode.

use burn::module::Param;
use burn::prelude::*;

use crate::{Checkpoint, Result, tensor_from_vec};

/// Batch norm with stored statistics and noise-conditioned gain/bias at z = 0:
/// `y = x s - mean s` with `s = 1 / sqrt(stored_var + 1e-5)`. The `gain`/`bias` linear layers
/// see z = 0 and contribute exactly gain 1 and bias 0, so they are not kept.
#[derive(Module, Debug)]
pub struct NoiseBnEval {
    /// Per-channel scale `s`, `[C]`.
    pub scale: Param<Tensor<1>>,
    /// Per-channel shift `-mean s`, `[C]`.
    pub shift: Param<Tensor<1>>,
}

/// The epsilon of the official batch norm.
const EPS: f64 = 1e-5;

impl NoiseBnEval {
    /// Loads `prefix.bn.stored_mean` and `prefix.bn.stored_var` for `channels` channels and
    /// marks the unused noise layers (`prefix.gain.*`, `prefix.bias.*`, the counter) as read.
    pub fn load(ckpt: &Checkpoint, prefix: &str, channels: usize, device: &Device) -> Result<Self> {
        Self::load_stats(ckpt, prefix, "bn", channels, device)
    }

    /// The partial NoiseBN of the decoders (`prefix.pbn.*`), which in eval is the same batch
    /// norm applied to all of x.
    pub fn load_partial(ckpt: &Checkpoint, prefix: &str, channels: usize, device: &Device) -> Result<Self> {
        Self::load_stats(ckpt, prefix, "pbn", channels, device)
    }

    fn load_stats(ckpt: &Checkpoint, prefix: &str, bn: &str, channels: usize, device: &Device) -> Result<Self> {
        let mean = ckpt.get(&format!("{prefix}.{bn}.stored_mean"), &[channels])?;
        let var = ckpt.get(&format!("{prefix}.{bn}.stored_var"), &[channels])?;
        let scale: Vec<f32> = var.data.iter().map(|&v| (1.0 / (v as f64 + EPS).sqrt()) as f32).collect();
        let shift: Vec<f32> = mean.data.iter().zip(&scale).map(|(&m, &s)| -m * s).collect();
        for part in ["gain.", "bias.", &format!("{bn}.accumulation_counter")] {
            ckpt.mark_used(&format!("{prefix}.{part}"));
        }
        Ok(Self {
            scale: Param::from_tensor(tensor_from_vec(scale, [channels], device)),
            shift: Param::from_tensor(tensor_from_vec(shift, [channels], device)),
        })
    }

    /// # Shapes
    /// `[batch, C, height, width] -> same`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let c = self.scale.dims()[0];
        x * self.scale.val().reshape([1, c, 1, 1]) + self.shift.val().reshape([1, c, 1, 1])
    }
}
