//! The one place that chooses a convolution's algorithm, for the forward and both gradients:
//! a direct sum for stride-1 layers of at most four output channels ([`crate::direct`]),
//! Winograd's F(4x4, 3x3) for 3x3 stride-1 layers from 32 channels on images of enough tiles,
//! F(2x2, 3x3) for those from 64 channels on smaller images, F(2x2, 5x5) for the 5x5 stride-1
//! forwards from 32 channels, F(4, 5) along one axis for the 1x5 and 5x1 stride-1 forwards from
//! 32 channels (RAFT's ConvGRU), a strided forward whose space-to-depth form is a 3x3 convolution
//! that Winograd takes as that form ([`crate::space_to_depth`]), im2col + gemm for the rest (and
//! a shifted-band gemm for the weight gradient of other stride-1 layers).
//!
//! A caller that keeps each weight's transformed kernel from call to call (inference:
//! `model::cpu`'s cache) chooses by [`kept_algorithm`], [`transformed_kernel`] and
//! [`conv2d_with`]; without the per-call transform F(4x4, 3x3) pays on smaller images.
//!
//! `SLR_CPU_KERNELS` in the environment narrows the choice, to compare or to rule an algorithm
//! out: `im2col` keeps every convolution on im2col + gemm; `winograd2` keeps the 3x3 layers on
//! F(2x2, 3x3) (which rounds ~20x less; the 5x5 ones stay on F(2x2, 5x5)). (`burn`, which
//! turns the native kernels off altogether, is read by `model`.)

use std::sync::OnceLock;

use crate::conv_grad;
use crate::direct;
use crate::gemm::TILE_FLOATS;
use crate::im2col;
use crate::shape::ConvShape;
use crate::space_to_depth;
use crate::winograd::{f2, f2k5, f4, line};

/// A convolution algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// Tiled im2col + gemm ([`crate::im2col`]), any geometry.
    Im2col,
    /// The direct sum over taps ([`crate::direct`]) for stride-1 layers of at most
    /// [`direct::MAX_OUT`] output channels: the forward only; the weight gradient takes the
    /// shifted-band gemms.
    Direct,
    /// Winograd's F(2x2, 3x3) ([`crate::winograd::f2`]).
    WinogradF2,
    /// Winograd's F(4x4, 3x3) ([`crate::winograd::f4`]).
    WinogradF4,
    /// Winograd's F(2x2, 5x5) ([`crate::winograd::f2k5`]): the forward only; the weight
    /// gradient takes the shifted-band gemms.
    WinogradF2K5,
    /// Winograd's F(4, 5) along one axis, for 1x5 and 5x1 kernels ([`crate::winograd::line`]):
    /// the forward only; the weight gradient takes the shifted-band gemms.
    WinogradLine,
    /// A strided convolution computed as the stride-1 3x3 one of its space-to-depth input
    /// ([`crate::space_to_depth`]), by Winograd; the forward only: its gradients are im2col's.
    SpaceToDepth,
}

fn setting() -> Option<&'static str> {
    static SETTING: OnceLock<Option<String>> = OnceLock::new();
    SETTING
        .get_or_init(|| std::env::var("SLR_CPU_KERNELS").ok())
        .as_deref()
}

/// The algorithm that computes `shape` (forward and weight gradient alike, but for
/// [`Algorithm::WinogradF2K5`], [`Algorithm::WinogradLine`] and [`Algorithm::SpaceToDepth`]).
pub fn algorithm(shape: &ConvShape) -> Algorithm {
    choose(shape, f4::applies(shape))
}

/// The algorithm for the forward of `shape` when the caller keeps the weight's transformed
/// kernel from call to call ([`transformed_kernel`]; inference): F(4x4, 3x3) takes smaller
/// images than in [`algorithm`], since its per-call kernel transform was what made them slower.
pub fn kept_algorithm(shape: &ConvShape) -> Algorithm {
    choose(shape, f4::applies_kept(shape))
}

/// The choice of [`algorithm`], with `four` whether F(4x4, 3x3) would take the shape.
fn choose(shape: &ConvShape, four: bool) -> Algorithm {
    let winograd = setting() != Some("im2col");
    if winograd && direct::applies(shape) {
        Algorithm::Direct
    } else if winograd && setting() != Some("winograd2") && four {
        Algorithm::WinogradF4
    } else if winograd && f2::applies(shape) {
        Algorithm::WinogradF2
    } else if winograd && f2k5::applies(shape) {
        Algorithm::WinogradF2K5
    } else if winograd && line::applies(shape) {
        Algorithm::WinogradLine
    } else if winograd
        && space_to_depth::reduced(shape)
            .is_some_and(|r| matches!(algorithm(&r), Algorithm::WinogradF2 | Algorithm::WinogradF4))
    {
        Algorithm::SpaceToDepth
    } else {
        Algorithm::Im2col
    }
}

/// `out = conv(x, weight) + bias`, by [`algorithm`].
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, kh, kw]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major. The caller checks that `shape.output()` is `Some`.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    let algorithm = algorithm(shape);
    let kernel = transformed_kernel(weight, shape, algorithm);
    conv2d_with(algorithm, x, weight, kernel.as_deref(), bias, shape)
}

/// The kernels of `weight` as `algorithm`'s Winograd form computes with them (for
/// [`Algorithm::SpaceToDepth`], those of the rearranged kernel); `None` for im2col, which takes
/// the weight as it is. A caller that convolves many inputs with one weight (inference) keeps
/// it, keyed by the algorithm, and passes it to [`conv2d_with`].
pub fn transformed_kernel(
    weight: &[f32],
    shape: &ConvShape,
    algorithm: Algorithm,
) -> Option<Vec<f32>> {
    let (c_out, c_in) = (shape.c_out, shape.input[1]);
    match algorithm {
        Algorithm::WinogradF4 => Some(f4::transform_kernels(weight, c_out, c_in)),
        Algorithm::WinogradF2 => Some(f2::transform_kernels(weight, c_out, c_in)),
        Algorithm::WinogradF2K5 => Some(f2k5::transform_kernels(weight, c_out, c_in)),
        Algorithm::WinogradLine => Some(line::transform_kernels(weight, c_out, c_in)),
        Algorithm::SpaceToDepth => {
            let reduced = space_to_depth::reduced(shape).expect("chosen for it");
            let rearranged = space_to_depth::weight(weight, shape, &reduced);
            transformed_kernel(&rearranged, &reduced, self::algorithm(&reduced))
        }
        Algorithm::Im2col | Algorithm::Direct => None,
    }
}

/// The form whose kernels [`transformed_kernel`] makes for `algorithm` on `shape`: for
/// [`Algorithm::SpaceToDepth`] that of its stride-1 form (which depends on the input's size),
/// otherwise `algorithm` itself. A cache of transformed kernels keys them by it.
pub fn kernel_form(shape: &ConvShape, algorithm: Algorithm) -> Algorithm {
    match algorithm {
        Algorithm::SpaceToDepth => {
            self::algorithm(&space_to_depth::reduced(shape).expect("chosen for it"))
        }
        other => other,
    }
}

/// `out = conv(x, weight) + bias` by `algorithm` (one that [`algorithm`] or [`kept_algorithm`]
/// chose for `shape`), with `kernel = transformed_kernel(weight, shape, algorithm)` made before,
/// or `None` to have it made here. Panics when `kernel` is not of that algorithm's length.
///
/// # Shapes
/// As [`conv2d`].
pub fn conv2d_with(
    algorithm: Algorithm,
    x: &[f32],
    weight: &[f32],
    kernel: Option<&[f32]>,
    bias: Option<&[f32]>,
    shape: &ConvShape,
) -> Vec<f32> {
    match algorithm {
        Algorithm::Im2col => return im2col::conv2d(x, weight, bias, shape),
        Algorithm::Direct => return direct::conv2d(x, weight, bias, shape),
        _ => {}
    }
    let Some(u) = kernel else {
        let u = transformed_kernel(weight, shape, algorithm).expect("a Winograd form");
        return conv2d_with(algorithm, x, weight, Some(&u), bias, shape);
    };
    if let Some(points) = points(algorithm) {
        assert_eq!(
            u.len(),
            points * shape.c_out * shape.input[1],
            "a kernel of {algorithm:?}"
        );
    }
    match algorithm {
        Algorithm::WinogradF4 => f4::forward(x, u, bias, shape),
        Algorithm::WinogradF2 => f2::forward(x, u, bias, shape),
        Algorithm::WinogradF2K5 => f2k5::forward(x, u, bias, shape),
        Algorithm::WinogradLine => line::forward(x, u, bias, shape),
        Algorithm::SpaceToDepth => {
            let reduced = space_to_depth::reduced(shape).expect("chosen for it");
            let phases = space_to_depth::input(x, shape, &reduced);
            // Its stride-1 form by a Winograd form, as `choose` checked.
            conv2d_with(
                self::algorithm(&reduced),
                &phases,
                &[],
                Some(u),
                bias,
                &reduced,
            )
        }
        Algorithm::Im2col | Algorithm::Direct => unreachable!("returned above"),
    }
}

/// The transform points per (output, input) channel pair of a Winograd form's kernels; `None`
/// for im2col and for space to depth (whose kernels are those of its stride-1 form).
fn points(algorithm: Algorithm) -> Option<usize> {
    match algorithm {
        Algorithm::WinogradF2 => Some(16),
        Algorithm::WinogradF4 | Algorithm::WinogradF2K5 => Some(36),
        Algorithm::WinogradLine => Some(8),
        Algorithm::Im2col | Algorithm::Direct | Algorithm::SpaceToDepth => None,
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
        Algorithm::Im2col
        | Algorithm::Direct
        | Algorithm::WinogradF2K5
        | Algorithm::WinogradLine
            if shape.stride == [1, 1] && !shape.pointwise() =>
        {
            // Both copies of a band together about 2 MiB.
            conv_grad::shifted_weight_grad(x, grad, shape, 4 * TILE_FLOATS)
        }
        Algorithm::Im2col
        | Algorithm::Direct
        | Algorithm::WinogradF2K5
        | Algorithm::WinogradLine
        | Algorithm::SpaceToDepth => conv_grad::im2col_weight_grad(x, grad, shape),
    }
}

/// `d loss / d bias` from `d loss / d out` (see [`conv_grad::conv2d_bias_grad`]).
pub use conv_grad::conv2d_bias_grad;

#[cfg(test)]
mod tests;
