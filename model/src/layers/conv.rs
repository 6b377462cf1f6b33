//! A 2D convolution whose spectral normalisation is folded into the weight.

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;

use crate::{Checkpoint, Result, tensor_from_vec};

/// `Conv2d` (square kernel, symmetric padding and stride) with an optional bias.
///
/// Loaded from the official spectral-normed keys `weight_orig`, `weight_u`, `weight_v` (and
/// `bias`): in eval, PyTorch's spectral norm performs no power iteration and uses
/// `W = weight_orig / sigma`, `sigma = u . (weight_orig.reshape(out, -1) @ v)`.
#[derive(Module, Debug)]
pub struct Conv2dFolded {
    /// `[out, in, k, k]`.
    pub weight: Param<Tensor<4>>,
    /// `[out]`.
    pub bias: Option<Param<Tensor<1>>>,
    /// Padding on every side, pixels.
    pub padding: usize,
    /// Stride, pixels.
    pub stride: usize,
}

impl Conv2dFolded {
    /// Loads `prefix.weight_orig/_u/_v` (+ `prefix.bias` when `bias`) for an `in -> out`
    /// convolution with a `k x k` kernel.
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        [c_in, c_out, k]: [usize; 3],
        bias: bool,
        padding: usize,
        device: &Device,
    ) -> Result<Self> {
        let w = ckpt.get(&format!("{prefix}.weight_orig"), &[c_out, c_in, k, k])?;
        let u = ckpt.get(&format!("{prefix}.weight_u"), &[c_out])?;
        let v = ckpt.get(&format!("{prefix}.weight_v"), &[c_in * k * k])?;
        let folded = fold_spectral(&w.data, &u.data, &v.data, c_out);
        let weight = Param::from_tensor(tensor_from_vec(folded, [c_out, c_in, k, k], device));
        let bias = if bias {
            let b = ckpt.get(&format!("{prefix}.bias"), &[c_out])?;
            Some(Param::from_tensor(tensor_from_vec(b.data.clone(), [c_out], device)))
        } else {
            None
        };
        Ok(Self { weight, bias, padding, stride: 1 })
    }

    /// Loads a plain (not spectral-normed) convolution: `prefix.weight` and `prefix.bias`.
    pub fn load_plain(ckpt: &Checkpoint, prefix: &str, [c_in, c_out, k]: [usize; 3], padding: usize, device: &Device) -> Result<Self> {
        let w = ckpt.get(&format!("{prefix}.weight"), &[c_out, c_in, k, k])?;
        let b = ckpt.get(&format!("{prefix}.bias"), &[c_out])?;
        Ok(Self {
            weight: Param::from_tensor(tensor_from_vec(w.data.clone(), [c_out, c_in, k, k], device)),
            bias: Some(Param::from_tensor(tensor_from_vec(b.data.clone(), [c_out], device))),
            padding,
            stride: 1,
        })
    }

    /// The same convolution with another stride.
    pub fn with_stride(mut self, stride: usize) -> Self {
        self.stride = stride;
        self
    }

    /// # Shapes
    /// `[batch, in, height, width] -> [batch, out, (height + 2p - k) / stride + 1, ...]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let (p, s) = (self.padding, self.stride);
        conv2d(x, self.weight.val(), self.bias.as_ref().map(|b| b.val()), ConvOptions::new([s, s], [p, p], [1, 1], 1))
    }
}

/// `weight_orig / sigma` with `sigma = u . (W v)` (W as `[out, in*k*k]`), in f64.
pub(crate) fn fold_spectral(w: &[f32], u: &[f32], v: &[f32], rows: usize) -> Vec<f32> {
    let cols = w.len() / rows;
    let mut sigma = 0.0f64;
    for r in 0..rows {
        let wv: f64 = (0..cols).map(|c| w[r * cols + c] as f64 * v[c] as f64).sum();
        sigma += u[r] as f64 * wv;
    }
    w.iter().map(|&x| (x as f64 / sigma) as f32).collect()
}
