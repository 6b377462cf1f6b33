//! The one place that chooses a convolution's algorithm, for the forward and both gradients:
//! Winograd's F(4x4, 3x3) for 3x3 stride-1 layers from 32 channels on images of enough tiles,
//! F(2x2, 3x3) for those from 64 channels on smaller images, im2col + gemm for the rest (and a
//! shifted-band gemm for the weight gradient of other stride-1 layers).
//!
//! `SLR_CPU_KERNELS` in the environment narrows the choice, to compare or to rule an algorithm
//! out: `im2col` keeps every convolution on im2col + gemm; `winograd2` keeps Winograd's layers
//! on F(2x2, 3x3) (which rounds ~20x less). (`burn`, which turns the native kernels off
//! altogether, is read by `model`.)

use std::sync::OnceLock;

use crate::conv_grad;
use crate::gemm::TILE_FLOATS;
use crate::im2col;
use crate::shape::ConvShape;
use crate::winograd::{f2, f4};

/// A convolution algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// Tiled im2col + gemm ([`crate::im2col`]), any geometry.
    Im2col,
    /// Winograd's F(2x2, 3x3) ([`crate::winograd::f2`]).
    WinogradF2,
    /// Winograd's F(4x4, 3x3) ([`crate::winograd::f4`]).
    WinogradF4,
}

fn setting() -> Option<&'static str> {
    static SETTING: OnceLock<Option<String>> = OnceLock::new();
    SETTING
        .get_or_init(|| std::env::var("SLR_CPU_KERNELS").ok())
        .as_deref()
}

/// The algorithm that computes `shape` (forward and weight gradient alike).
pub fn algorithm(shape: &ConvShape) -> Algorithm {
    let winograd = setting() != Some("im2col");
    if winograd && setting() != Some("winograd2") && f4::applies(shape) {
        Algorithm::WinogradF4
    } else if winograd && f2::applies(shape) {
        Algorithm::WinogradF2
    } else {
        Algorithm::Im2col
    }
}

/// `out = conv(x, weight) + bias`.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, kh, kw]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major. The caller checks that `shape.output()` is `Some`.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    match algorithm(shape) {
        Algorithm::WinogradF4 => f4::conv2d(x, weight, bias, shape),
        Algorithm::WinogradF2 => f2::conv2d(x, weight, bias, shape),
        Algorithm::Im2col => im2col::conv2d(x, weight, bias, shape),
    }
}

/// `d loss / d x` from `d loss / d out`: for stride 1 the transposed convolution (itself
/// dispatched by [`conv2d`]), otherwise col2im.
///
/// # Shapes
/// `grad [B, C_out, OH, OW]`, `weight [C_out, C_in, kh, kw]` -> `[B, C_in, H, W]`, row-major.
pub fn conv2d_input_grad(grad: &[f32], weight: &[f32], shape: &ConvShape) -> Vec<f32> {
    match conv_grad::transposable(shape) {
        Some(padding) => {
            let (rotated, transposed) = conv_grad::transposed(weight, shape, padding);
            conv2d(grad, &rotated, None, &transposed)
        }
        None => conv_grad::col2im_grad(grad, weight, shape),
    }
}

/// `d loss / d weight` from `d loss / d out`, summed over images and bands in a fixed order,
/// so the result does not depend on scheduling.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `grad [B, C_out, OH, OW]` -> `[C_out, C_in, kh, kw]`, row-major.
pub fn conv2d_weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    match algorithm(shape) {
        Algorithm::WinogradF4 => f4::weight_grad(x, grad, shape),
        Algorithm::WinogradF2 => f2::weight_grad(x, grad, shape),
        Algorithm::Im2col if shape.stride == [1, 1] && !shape.pointwise() => {
            // Both copies of a band together about 2 MiB.
            conv_grad::shifted_weight_grad(x, grad, shape, 4 * TILE_FLOATS)
        }
        Algorithm::Im2col => conv_grad::im2col_weight_grad(x, grad, shape),
    }
}

/// `d loss / d bias` from `d loss / d out` (see [`conv_grad::conv2d_bias_grad`]).
pub use conv_grad::conv2d_bias_grad;

#[cfg(test)]
mod tests;
