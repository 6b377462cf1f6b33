//! A 2D convolution, optionally spectral-normalised as `torch.nn.utils.spectral_norm` does.

use crate::cpu::{conv2d, conv2d_relu};
use burn::module::{Param, RunningState};
use burn::prelude::*;
use burn::tensor::ops::ConvOptions;

use crate::weights::{conv as keys, join};
use crate::{Checkpoint, Result};

/// Spectral normalisation of a weight `W` (`[out, ...]`, seen as a matrix `[out, rest]`):
/// `W / sigma` with `sigma = u . (W v)`.
///
/// Training mode (an autodiff device) first runs one power iteration without gradient,
/// `v = normalize(W^T u)`, `u = normalize(W v)` (eps 1e-12), and stores the new `u`, `v`;
/// the gradient flows through `sigma` as in PyTorch. Eval uses the stored vectors.
/// Keys `weight_u` (`[out]`) and `weight_v` (`[rest]`).
#[derive(Module, Debug)]
pub struct SpectralNorm {
    /// Left singular vector estimate, `[out]`.
    pub u: RunningState<Tensor<1>>,
    /// Right singular vector estimate, `[rest]`.
    pub v: RunningState<Tensor<1>>,
}

impl SpectralNorm {
    /// Loads `prefix.weight_u` (`rows`) and `prefix.weight_v` (`cols`).
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        rows: usize,
        cols: usize,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            u: ckpt.running(&join(&[prefix, keys::WEIGHT_U]), [rows], device)?,
            v: ckpt.running(&join(&[prefix, keys::WEIGHT_V]), [cols], device)?,
        })
    }

    /// `sigma = u . (W v)` of `w` with the stored vectors (eval), `[1]`.
    pub fn sigma<const D: usize>(&self, w: Tensor<D>) -> Tensor<1> {
        let dims = w.dims();
        let rows = dims[0];
        let cols = dims.iter().skip(1).product::<usize>();
        let mat = w.reshape([rows, cols]);
        let (u, v) = (
            self.u.value().reshape([rows, 1]),
            self.v.value().reshape([cols, 1]),
        );
        u.transpose().matmul(mat.matmul(v)).reshape([1])
    }

    /// `w / sigma`.
    pub fn normalize<const D: usize>(&self, w: Tensor<D>) -> Tensor<D> {
        let dims = w.dims();
        let rows = dims[0];
        let cols = dims.iter().skip(1).product::<usize>();
        let mat = w.clone().reshape([rows, cols]);
        let (u, v) = if w.device().is_autodiff() {
            let m = mat.clone().detach();
            let v = unit(
                m.clone()
                    .transpose()
                    .matmul(self.u.value_sync().reshape([rows, 1])),
            );
            let u = unit(m.matmul(v.clone()));
            self.u.update(u.clone().reshape([rows]));
            self.v.update(v.clone().reshape([cols]));
            (u, v)
        } else {
            (
                self.u.value().reshape([rows, 1]),
                self.v.value().reshape([cols, 1]),
            )
        };
        let sigma = u.transpose().matmul(mat.matmul(v)); // [1, 1]
        w / sigma.reshape([1usize; D])
    }
}

/// `x / max(||x||, 1e-12)` for a column vector.
fn unit(x: Tensor<2>) -> Tensor<2> {
    let norm = x
        .clone()
        .powi_scalar(2)
        .sum()
        .sqrt()
        .clamp_min(1e-12)
        .reshape([1, 1]);
    x / norm
}

/// `Conv2d` (square kernel, symmetric padding and stride) with an optional bias and optional
/// spectral normalisation.
///
/// With spectral norm, `weight` is the official `weight_orig` and the effective weight is
/// `weight_orig / sigma` (see [`SpectralNorm`]).
#[derive(Module, Debug)]
pub struct Conv2d {
    /// `[out, in, k, k]` (`weight_orig` when spectral-normed).
    pub weight: Param<Tensor<4>>,
    /// `[out]`.
    pub bias: Option<Param<Tensor<1>>>,
    /// Spectral normalisation of `weight`, when the official layer has it.
    pub spectral: Option<SpectralNorm>,
    /// Padding on every side, pixels.
    #[module(skip)]
    pub padding: usize,
    /// Stride, pixels.
    #[module(skip)]
    pub stride: usize,
}

impl Conv2d {
    /// Loads the spectral-normed `prefix.weight_orig/_u/_v` (+ `prefix.bias` when `bias`) for
    /// an `in -> out` convolution with a `k x k` kernel.
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        [c_in, c_out, k]: [usize; 3],
        bias: bool,
        padding: usize,
        device: &Device,
    ) -> Result<Self> {
        let weight = ckpt.param(
            &join(&[prefix, keys::WEIGHT_ORIG]),
            [c_out, c_in, k, k],
            device,
        )?;
        let spectral = Some(SpectralNorm::load(
            ckpt,
            prefix,
            c_out,
            c_in * k * k,
            device,
        )?);
        let bias = if bias {
            Some(ckpt.param(&join(&[prefix, keys::BIAS]), [c_out], device)?)
        } else {
            None
        };
        Ok(Self {
            weight,
            bias,
            spectral,
            padding,
            stride: 1,
        })
    }

    /// Loads a plain (not spectral-normed) convolution: `prefix.weight` and `prefix.bias`.
    pub fn load_plain(
        ckpt: &Checkpoint,
        prefix: &str,
        [c_in, c_out, k]: [usize; 3],
        padding: usize,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            weight: ckpt.param(&join(&[prefix, keys::WEIGHT]), [c_out, c_in, k, k], device)?,
            bias: Some(ckpt.param(&join(&[prefix, keys::BIAS]), [c_out], device)?),
            spectral: None,
            padding,
            stride: 1,
        })
    }

    /// The same convolution with another stride.
    pub fn with_stride(mut self, stride: usize) -> Self {
        self.stride = stride;
        self
    }

    /// The weight the convolution applies (`weight_orig / sigma` with spectral norm). In
    /// training mode this runs the power iteration: call it once per forward.
    ///
    /// In inference on the CPU the normalised weight depends on the stored values alone: it is
    /// made once and kept while they live ([`crate::cpu::derived`]), so that its transformed
    /// kernel is kept too.
    pub fn effective_weight(&self) -> Tensor<4> {
        match &self.spectral {
            Some(sn) => crate::cpu::derived("W / sigma", &self.spectral_sources(), || {
                sn.normalize(self.weight.val())
            }),
            None => self.weight.val(),
        }
    }

    /// What the spectral normalisation depends on: the weight and the stored vectors (`None`
    /// for each that is not a plain flex tensor, which keeps nothing: training).
    fn spectral_sources(&self) -> Vec<Option<crate::cpu::Source>> {
        let mut sources = vec![crate::cpu::source(&self.weight.val())];
        if let Some(sn) = &self.spectral {
            sources.push(crate::cpu::source(&sn.u.value()));
            sources.push(crate::cpu::source(&sn.v.value()));
        }
        sources
    }

    /// Output channels.
    pub fn out_channels(&self) -> usize {
        self.weight.dims()[0]
    }

    /// # Shapes
    /// `[batch, in, height, width] -> [batch, out, (height + 2p - k) / stride + 1, ...]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.apply(x, false)
    }

    /// `relu(self.forward(x))`, fused on the CPU.
    ///
    /// # Shapes
    /// As [`Self::forward`].
    pub fn forward_relu(&self, x: Tensor<4>) -> Tensor<4> {
        self.apply(x, true)
    }

    /// The convolution with `weight` in place of [`Self::effective_weight`] (one computed
    /// for several inputs: the power iteration then runs once for all of them).
    ///
    /// # Shapes
    /// As [`Self::forward`]; `weight` as [`Self::weight`].
    pub fn forward_with(&self, x: Tensor<4>, weight: Tensor<4>) -> Tensor<4> {
        self.apply_weight(x, weight, false)
    }

    /// The convolution, followed by a ReLU when `relu`.
    ///
    /// Spectral norm in inference on the CPU, where the output is smaller than the weight (the
    /// deep layers on small images): `conv(x, W) / sigma + b` in one pass over the output
    /// instead of `W / sigma` written anew at every call (the same value up to rounding).
    fn apply(&self, x: Tensor<4>, relu: bool) -> Tensor<4> {
        if let Some(sn) = &self.spectral
            && crate::cpu::native(&x)
        {
            let [b, _, h, w] = x.dims();
            let [c_out, c_in, kh, kw] = self.weight.dims();
            let (p, s) = (self.padding, self.stride);
            let out = |n: usize, k: usize| (n + 2 * p).saturating_sub(k) / s + 1;
            if b * c_out * out(h, kh) * out(w, kw) < c_out * c_in * kh * kw {
                let inv = crate::cpu::derived("1 / sigma", &self.spectral_sources(), || {
                    sn.sigma(self.weight.val()).recip().repeat_dim(0, c_out)
                });
                let shift = match &self.bias {
                    Some(bias) => bias.val(),
                    None => Tensor::zeros([c_out], &x.device()),
                };
                let y = conv2d(
                    x,
                    self.weight.val(),
                    None,
                    ConvOptions::new([s, s], [p, p], [1, 1], 1),
                );
                return crate::cpu::channel_affine(y, inv, shift, relu);
            }
        }
        self.apply_weight(x, self.effective_weight(), relu)
    }

    fn apply_weight(&self, x: Tensor<4>, weight: Tensor<4>, relu: bool) -> Tensor<4> {
        let (p, s) = (self.padding, self.stride);
        let op = if relu { conv2d_relu } else { conv2d };
        op(
            x,
            weight,
            self.bias.as_ref().map(|b| b.val()),
            ConvOptions::new([s, s], [p, p], [1, 1], 1),
        )
    }
}
