//! Plain layers of the perception networks (Depth Anything, RAFT) as PyTorch defines them:
//! `nn.Linear`, `nn.LayerNorm`, `nn.Conv2d` with any kernel, stride and padding, and
//! `nn.ConvTranspose2d` with kernel = stride. Loaded from a [`Checkpoint`] under the
//! module's own key names (`prefix.weight`, `prefix.bias`).

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::ops::{ConvOptions, ConvTransposeOptions};

use crate::{Checkpoint, Result};

/// `nn.Linear(in, out)`: `y = x W^T + b`.
#[derive(Module, Debug)]
pub struct Linear {
    /// `[in, out]` (the checkpoint's `[out, in]`, transposed once at load into its own
    /// row-major values: [`Linear::new`]).
    pub weight_t: Param<Tensor<2>>,
    /// `[out]`.
    pub bias: Option<Param<Tensor<1>>>,
}

impl Linear {
    /// Loads `prefix.weight [out, in]` and, when `bias`, `prefix.bias [out]`.
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        [c_in, c_out]: [usize; 2],
        bias: bool,
        device: &Device,
    ) -> Result<Self> {
        let w = ckpt.param(&format!("{prefix}.weight"), [c_out, c_in], device)?;
        let bias = if bias {
            Some(ckpt.param(&format!("{prefix}.bias"), [c_out], device)?)
        } else {
            None
        };
        Ok(Self::new(w.val(), bias))
    }

    /// The layer of `weight [out, in]` and `bias [out]`: the weight transposed into row-major
    /// values of its own (a transposed view would be copied at every product).
    pub fn new(weight: Tensor<2>, bias: Option<Param<Tensor<1>>>) -> Self {
        let device = weight.device();
        let weight_t = Tensor::from_data(weight.transpose().into_data(), &device);
        Self {
            weight_t: Param::from_tensor(weight_t),
            bias,
        }
    }

    /// The layers of one input side by side, as one: `parts`' outputs concatenated in order
    /// (a ViT's query, key and value projections as one product). Each part has a bias, or
    /// none has.
    ///
    /// # Panics
    /// If `parts` is empty, their inputs differ, or some but not all have a bias.
    pub fn stacked(parts: Vec<Linear>) -> Self {
        assert!(!parts.is_empty(), "no layers to stack");
        let with_bias = parts.iter().filter(|p| p.bias.is_some()).count();
        assert!(
            with_bias == 0 || with_bias == parts.len(),
            "a bias on some stacked layers only"
        );
        let device = parts[0].weight_t.device();
        let (weights, biases): (Vec<_>, Vec<_>) = parts
            .into_iter()
            .map(|p| (p.weight_t.val(), p.bias.map(|b| b.val())))
            .unzip();
        // Row-major values of its own, as `new` makes them.
        let weight_t = Tensor::from_data(Tensor::cat(weights, 1).into_data(), &device);
        let bias = (with_bias > 0)
            .then(|| Param::from_tensor(Tensor::cat(biases.into_iter().flatten().collect(), 0)));
        Self {
            weight_t: Param::from_tensor(weight_t),
            bias,
        }
    }

    /// # Shapes
    /// `[B, N, in] -> [B, N, out]`
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, n, c] = x.dims();
        let w = self.weight_t.val();
        let out = w.dims()[1];
        let y = crate::cpu::linear(
            x.reshape([b * n, c]),
            w,
            self.bias.as_ref().map(|b| b.val()),
        );
        y.reshape([b, n, out])
    }
}

/// `nn.LayerNorm(C, eps)` over the last dimension (biased variance).
#[derive(Module, Debug)]
pub struct LayerNorm {
    /// `[C]`.
    pub weight: Param<Tensor<1>>,
    /// `[C]`.
    pub bias: Param<Tensor<1>>,
    /// Added to the variance.
    #[module(skip)]
    pub eps: f64,
}

impl LayerNorm {
    /// Loads `prefix.weight` and `prefix.bias`, both `[channels]`.
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        channels: usize,
        eps: f64,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            weight: ckpt.param(&format!("{prefix}.weight"), [channels], device)?,
            bias: ckpt.param(&format!("{prefix}.bias"), [channels], device)?,
            eps,
        })
    }

    /// # Shapes
    /// `[B, N, C] -> [B, N, C]`
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        crate::cpu::layer_norm(x, self.weight.val(), self.bias.val(), self.eps)
    }
}

/// `nn.Conv2d` with a `[kh, kw]` kernel, per-axis stride and symmetric per-axis padding; on
/// the flex CPU device it runs as the native convolution ([`crate::cpu::conv2d`]).
#[derive(Module, Debug)]
pub struct Conv {
    /// `[out, in, kh, kw]`.
    pub weight: Param<Tensor<4>>,
    /// `[out]`.
    pub bias: Option<Param<Tensor<1>>>,
    /// `[rows, columns]`.
    #[module(skip)]
    pub stride: [usize; 2],
    /// Zeros added on both sides, `[rows, columns]`.
    #[module(skip)]
    pub padding: [usize; 2],
}

/// The geometry of a [`Conv`]: `[in, out]` channels, `[kh, kw]` kernel, stride, padding.
#[derive(Clone, Copy, Debug)]
pub struct ConvSpec {
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// `[kh, kw]`.
    pub kernel: [usize; 2],
    /// `[rows, columns]`.
    pub stride: [usize; 2],
    /// `[rows, columns]`.
    pub padding: [usize; 2],
    /// Whether the layer has a bias.
    pub bias: bool,
}

impl ConvSpec {
    /// A `k x k` convolution with stride 1 and PyTorch's "same" padding `k / 2`, with a bias.
    pub fn same(c_in: usize, c_out: usize, k: usize) -> Self {
        Self {
            c_in,
            c_out,
            kernel: [k, k],
            stride: [1, 1],
            padding: [k / 2, k / 2],
            bias: true,
        }
    }

    /// The same with stride `s` on both axes.
    pub fn stride(mut self, s: usize) -> Self {
        self.stride = [s, s];
        self
    }

    /// The same with `[rows, columns]` padding.
    pub fn padding(mut self, padding: [usize; 2]) -> Self {
        self.padding = padding;
        self
    }

    /// The same with a `[kh, kw]` kernel (padding unchanged).
    pub fn kernel(mut self, kernel: [usize; 2]) -> Self {
        self.kernel = kernel;
        self
    }

    /// The same without a bias.
    pub fn no_bias(mut self) -> Self {
        self.bias = false;
        self
    }
}

impl Conv {
    /// Loads `prefix.weight [out, in, kh, kw]` (and `prefix.bias [out]`) for `spec`.
    pub fn load(ckpt: &Checkpoint, prefix: &str, spec: ConvSpec, device: &Device) -> Result<Self> {
        let [kh, kw] = spec.kernel;
        let weight = ckpt.param(
            &format!("{prefix}.weight"),
            [spec.c_out, spec.c_in, kh, kw],
            device,
        )?;
        let bias = if spec.bias {
            Some(ckpt.param(&format!("{prefix}.bias"), [spec.c_out], device)?)
        } else {
            None
        };
        Ok(Self {
            weight,
            bias,
            stride: spec.stride,
            padding: spec.padding,
        })
    }

    fn options(&self) -> ConvOptions<2> {
        ConvOptions::new(self.stride, self.padding, [1, 1], 1)
    }

    /// # Shapes
    /// `[B, in, H, W] -> [B, out, (H + 2 p_h - kh) / s_h + 1, ...]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        crate::cpu::conv2d(
            x,
            self.weight.val(),
            self.bias.as_ref().map(|b| b.val()),
            self.options(),
        )
    }

    /// A 1x1 convolution (stride 1, no padding) of a grid of tokens, as [`Conv::forward`] of
    /// the grid `[B, in, h, w]` computes it, as one matrix product on the tokens: the grid is
    /// never made contiguous (a ViT's hidden states are `[B, h w, in]`; as a grid they are a
    /// permuted view that the convolution would copy).
    ///
    /// # Shapes
    /// `tokens [B, h w, in]` (row-major over the grid) `-> [B, out, h, w]` (a permuted view).
    ///
    /// # Panics
    /// If the layer is not 1x1 with stride 1 and no padding, or `h w` is not the token count.
    pub fn forward_tokens(&self, tokens: Tensor<3>, [h, w]: [usize; 2]) -> Tensor<4> {
        let [c_out, c_in, kh, kw] = self.weight.dims();
        assert!(
            [kh, kw, self.stride[0], self.stride[1]] == [1; 4] && self.padding == [0, 0],
            "forward_tokens of a 1x1 convolution"
        );
        let [b, n, c] = tokens.dims();
        assert!(
            n == h * w && c == c_in,
            "[{b}, {h} x {w}, {c_in}] tokens, not {:?}",
            [b, n, c]
        );
        let weight = self.weight.val().reshape([c_out, c_in]).transpose();
        let y = crate::cpu::linear(
            tokens.reshape([b * n, c]),
            weight,
            self.bias.as_ref().map(|b| b.val()),
        );
        y.reshape([b, h, w, c_out]).permute([0, 3, 1, 2])
    }

    /// `relu(self.forward(x))`, fused on the CPU.
    pub fn forward_relu(&self, x: Tensor<4>) -> Tensor<4> {
        crate::cpu::conv2d_relu(
            x,
            self.weight.val(),
            self.bias.as_ref().map(|b| b.val()),
            self.options(),
        )
    }
}

/// `nn.ConvTranspose2d(c, c, kernel_size = f, stride = f, padding = 0)`: each input pixel
/// becomes an `f x f` block.
#[derive(Module, Debug)]
pub struct ConvTranspose {
    /// `[in, out, f, f]` (PyTorch's layout).
    pub weight: Param<Tensor<4>>,
    /// `[out]`.
    pub bias: Param<Tensor<1>>,
}

impl ConvTranspose {
    /// Loads `prefix.weight [in, out, f, f]` and `prefix.bias [out]`.
    pub fn load(
        ckpt: &Checkpoint,
        prefix: &str,
        [c_in, c_out, f]: [usize; 3],
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            weight: ckpt.param(&format!("{prefix}.weight"), [c_in, c_out, f, f], device)?,
            bias: ckpt.param(&format!("{prefix}.bias"), [c_out], device)?,
        })
    }

    /// # Shapes
    /// `[B, in, H, W] -> [B, out, f H, f W]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let f = self.weight.dims()[2];
        burn::tensor::module::conv_transpose2d(
            x,
            self.weight.val(),
            Some(self.bias.val()),
            ConvTransposeOptions::new([f, f], [0, 0], [0, 0], [1, 1], 1),
        )
    }
}
