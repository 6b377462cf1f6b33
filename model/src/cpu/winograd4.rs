//! Winograd's F(4x4, 3x3) for the 3x3 stride-1 convolutions with 32 or more input channels:
//! each 4x4 block of outputs from its 6x6 input patch with 36 multiplications per (input,
//! output) channel pair instead of 144 (F(2x2, 3x3), [`super::winograd`], needs 64 for the same
//! outputs), through the pipeline of [`super::winograd_tiled`], with the interpolation points
//! 0, 1, -1, 2, -2 (Lavin & Gray, CVPR 2016).
//!
//! Its transforms multiply by 2, 4, 5, 8 and by 1/6, 1/12, 1/24, so its rounding error is
//! larger: relative to the largest output ~1e-6..1e-5 where F(2x2, 3x3) gives ~5e-7 (tested
//! against the definition; the SLR parity intermediates moved from <= 2.9e-6 to <= 3.5e-6).
//! Inference and the training forward use it from [`MIN_CHANNELS`] input channels on images of
//! at least [`MIN_TILES`] tiles (`SLR_CPU_KERNELS=winograd2` keeps F(2x2, 3x3) everywhere), and
//! so do the gradients. Training with it converges as with F(2x2, 3x3): on the CPU presets' synthetic clips (seed 0) the held-out L1
//! fell by 33% / 28% / 27% (fluid / background / joint) against 35% / 28% / 26%, and by
//! 32% / 28% / 29% once it took the 32-channel layers too. (Before small images went to
//! F(2x2, 3x3), the joint preset had reached only -19% with it.)

use super::conv::ConvShape;
use super::winograd_tiled::{self, Tiling};

/// Fewest input channels for which [`conv2d`] and [`weight_grad`] take a convolution
/// (measured here: 64->64 at 256x256 as the input gradient 53 -> 39 ms against F(2x2, 3x3),
/// 128->128 184 -> 125 ms; 32->32 at 256x256, which went to im2col before, forward 17-21 ->
/// 8-10 ms, training forward + both gradients 85 -> 48 ms, 32->64 112-134 -> 71-86 ms).
pub(super) const MIN_CHANNELS: usize = 32;

/// Whether [`conv2d`] takes this convolution: one it [`fits`] with at least [`MIN_TILES`]
/// output tiles over the batch.
pub(super) fn applies(shape: &ConvShape) -> bool {
    let [batch, ..] = shape.input;
    fits(shape)
        && shape
            .output()
            .is_some_and(|[_, _, oh, ow]| batch * oh.div_ceil(4) * ow.div_ceil(4) >= MIN_TILES)
}

/// Whether [`conv2d`] and [`weight_grad`] compute this convolution: 3x3, stride 1, no
/// dilation, at least [`MIN_CHANNELS`] input channels, an output.
pub(super) fn fits(shape: &ConvShape) -> bool {
    shape.kernel == [3, 3]
        && shape.stride == [1, 1]
        && shape.dilation == [1, 1]
        && shape.input[1] >= MIN_CHANNELS
        && shape.output().is_some()
}

/// Fewest 4x4 output tiles for which [`conv2d`] takes a convolution: its kernel transform (per
/// call, in f64) and its larger tile transforms cost more than F(2x2, 3x3) saves on small
/// images. Measured here against F(2x2, 3x3): 256->256 at 32x32 (64 tiles) 16.2 against 13.2 ms,
/// at 48x48 (144 tiles) 20.4 against 22.0, at 64x64 30.3 against 36.7; 384->256 at 23x31
/// 19.3 against 13.3.
const MIN_TILES: usize = 128;

/// The F(4x4, 3x3) tiling, points 0, 1, -1, 2, -2 and infinity.
pub(super) struct F4;

impl Tiling<4, 6> for F4 {
    const G: [[f64; 3]; 6] = [
        [0.25, 0.0, 0.0],
        [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
        [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
        [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
        [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
        [0.0, 0.0, 1.0],
    ];
    /// 128 measured the same, 512 5% slower.
    const BAND_TILES: usize = 256;
    /// Four bands of a few tiles each would pack all of `U` for gemms a few tiles wide.
    /// Measured here: 256->256 at 32x32 17.3 -> 15.8 ms, at 48x48 21.7 -> 22.6 (noise); at
    /// 64x64 (256 tiles) the bands are faster, 33 against 36 ms.
    const SMALL_TILES: usize = 256;

    #[inline(always)]
    fn bt([d0, d1, d2, d3, d4, d5]: [f32; 6]) -> [f32; 6] {
        [
            4.0 * d0 - 5.0 * d2 + d4,
            d3 + d4 - 4.0 * (d1 + d2),
            d4 - d3 + 4.0 * (d1 - d2),
            d4 - d2 + 2.0 * (d3 - d1),
            d4 - d2 + 2.0 * (d1 - d3),
            4.0 * d1 - 5.0 * d3 + d5,
        ]
    }

    #[inline(always)]
    fn at([m0, m1, m2, m3, m4, m5]: [f32; 6]) -> [f32; 4] {
        let (s12, d12) = (m1 + m2, m1 - m2);
        let (s34, d34) = (m3 + m4, m3 - m4);
        [
            m0 + s12 + s34,
            d12 + 2.0 * d34,
            s12 + 4.0 * s34,
            d12 + 8.0 * d34 + m5,
        ]
    }

    #[inline(always)]
    fn a([y0, y1, y2, y3]: [f32; 4]) -> [f32; 6] {
        let (s02, s13) = (y0 + y2, y1 + y3);
        let (q02, q13) = (y0 + 4.0 * y2, 2.0 * y1 + 8.0 * y3);
        [y0, s02 + s13, s02 - s13, q02 + q13, q02 - q13, y3]
    }
}

/// `out = conv(x, weight) + bias` for a convolution that [`fits`].
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, 3, 3]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major.
pub(super) fn conv2d(
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    shape: &ConvShape,
) -> Vec<f32> {
    winograd_tiled::conv2d::<4, 6, F4>(x, weight, bias, shape)
}

/// `d loss / d weight` of a convolution that [`fits`], from `d loss / d out`.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `grad [B, C_out, OH, OW]` -> `[C_out, C_in, 3, 3]`, row-major.
pub(super) fn weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    winograd_tiled::weight_grad::<4, 6, F4>(x, grad, shape)
}
