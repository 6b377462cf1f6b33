//! Resampling exactly as the official blocks: `AvgPool2d(3, 2, 1)` (padding counted),
//! `MaxPool2d(3, 2, 1)`, bilinear x2 with `align_corners = False` and nearest x2.
//!
//! The bilinear upsampling is written with slices and weighted sums (weights 1/4 and 3/4,
//! borders replicated), which is PyTorch's `align_corners = False` rule for a factor of 2 and
//! differentiates on every backend (Burn's bilinear `interpolate` has no backward on some).

use burn::prelude::*;

/// How a block changes resolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Resample {
    /// Keep the resolution.
    #[default]
    None,
    /// Halve it (average pooling 3x3, stride 2, padding 1; max pooling for masks).
    Down,
    /// Double it (bilinear; nearest for masks).
    Up,
}

/// `AvgPool2d(kernel 3, stride 2, padding 1, count_include_pad = True)`.
///
/// # Shapes
/// `[batch, C, H, W] -> [batch, C, ceil(H / 2), ceil(W / 2)]`
pub fn avg_pool_down(x: Tensor<4>) -> Tensor<4> {
    crate::cpu::avg_pool2d(x, 3, 2, 1)
}

/// `MaxPool2d(kernel 3, stride 2, padding 1)`.
pub fn max_pool_down(x: Tensor<4>) -> Tensor<4> {
    crate::cpu::max_pool2d(x, 3, 2, 1)
}

/// Bilinear x2 upsampling with `align_corners = False` along dims 2 and 3.
///
/// # Shapes
/// `[batch, C, H, W] -> [batch, C, 2H, 2W]`
pub fn bilinear_up2(x: Tensor<4>) -> Tensor<4> {
    match crate::cpu::bilinear_up2(&x) {
        Some(y) => y,
        None => bilinear_up2_tensor(x),
    }
}

/// [`bilinear_up2`] written with Burn's tensor operators (what runs off the CPU kernels).
pub(crate) fn bilinear_up2_tensor(x: Tensor<4>) -> Tensor<4> {
    let x = up2_axis(x, 3);
    up2_axis(x, 2)
}

fn up2_axis(x: Tensor<4>, dim: usize) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let n = x.dims()[dim];
    let (prev, next) = if n == 1 {
        (x.clone(), x.clone())
    } else {
        (
            Tensor::cat(
                vec![x.clone().narrow(dim, 0, 1), x.clone().narrow(dim, 0, n - 1)],
                dim,
            ),
            Tensor::cat(
                vec![
                    x.clone().narrow(dim, 1, n - 1),
                    x.clone().narrow(dim, n - 1, 1),
                ],
                dim,
            ),
        )
    };
    let even = prev * 0.25 + x.clone() * 0.75;
    let odd = x * 0.75 + next * 0.25;
    interleave(even, odd, dim, [b, c, h, w])
}

/// Interleaves two tensors along `dim` (even, odd, even, odd, ...).
fn interleave(even: Tensor<4>, odd: Tensor<4>, dim: usize, [b, c, h, w]: [usize; 4]) -> Tensor<4> {
    let stacked: Tensor<5> = Tensor::stack(vec![even, odd], dim + 1);
    if dim == 3 {
        stacked.reshape([b, c, h, 2 * w])
    } else {
        stacked.reshape([b, c, 2 * h, w])
    }
}

/// Nearest x2 upsampling (`nn.Upsample(scale_factor=2, mode="nearest")`).
pub fn nearest_up2(x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let x = interleave(x.clone(), x, 3, [b, c, h, w]);
    interleave(x.clone(), x, 2, [b, c, h, 2 * w])
}

impl Resample {
    /// Resamples features (average pooling / bilinear).
    pub fn features(self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Resample::None => x,
            Resample::Down => avg_pool_down(x),
            Resample::Up => bilinear_up2(x),
        }
    }

    /// Resamples a partial-convolution mask (max pooling / nearest).
    pub fn mask(self, m: Tensor<4>) -> Tensor<4> {
        match self {
            Resample::None => m,
            Resample::Down => max_pool_down(m),
            Resample::Up => nearest_up2(m),
        }
    }
}
