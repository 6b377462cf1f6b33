//! Winograd's F(6x6, 3x3) for the gradients of the 3x3 stride-1 convolutions in training:
//! each 6x6 block of outputs from its 8x8 input patch with 64 multiplications per (input,
//! output) channel pair, 1.78 per output against F(4x4, 3x3)'s 2.25 ([`super::winograd4`]),
//! through the pipeline of [`super::winograd_tiled`], with the interpolation points 0, 1, -1,
//! 2, -2, 1/2, -1/2 (as NNPACK's F(6x6, 3x3)).
//!
//! Its transforms multiply by up to 32 and 21/4, so it rounds about ten times more than
//! F(4x4, 3x3): relative to the largest value ~1e-5..1e-4 (tested against the definition).
//! That is why only the gradients take it, the input gradient (a convolution of the output
//! gradient) and the weight gradient, where the rounding is far below the noise of a
//! stochastic step, while every forward, in inference and in training, keeps F(4x4, 3x3) and
//! its parity with the official model. `SLR_CPU_KERNELS=winograd4` keeps the gradients on
//! F(4x4, 3x3), to compare.

use super::conv::ConvShape;
use super::winograd_tiled::{self, Tiling};

/// Whether the gradients take this convolution: one [`super::winograd4`] computes with at
/// least [`MIN_TILES`] 6x6 output tiles over the batch.
pub(super) fn applies(shape: &ConvShape) -> bool {
    let [batch, ..] = shape.input;
    super::winograd4::fits(shape)
        && shape
            .output()
            .is_some_and(|[_, _, oh, ow]| batch * oh.div_ceil(6) * ow.div_ceil(6) >= MIN_TILES)
}

/// Fewest 6x6 output tiles for which the gradients take F(6x6, 3x3) (about 192x192 outputs):
/// on smaller images its larger transforms, its kernel transform (64 points per channel pair,
/// per call) and the padding of partial tiles cost more than its gemms save. Measured here
/// against F(4x4, 3x3), minimum of 12 calls, three runs: 64->64 at 256x256 (1849 tiles) weight
/// gradient 22.1-23.9 -> 16.2-22.5 ms, input gradient 18.8-23.5 -> 16.3-21.8 (and 15.3-18.3 ->
/// 12.7-15.0 in a quieter hour); 128->128 at 128x128 (484 tiles) the weight gradient slower,
/// 23.6-23.9 -> 26.7-27.8 ms, the input gradient 14.9-16.1 -> 16.6-20.4.
const MIN_TILES: usize = 1024;

/// The F(6x6, 3x3) tiling, points 0, 1, -1, 2, -2, 1/2, -1/2 and infinity.
pub(super) struct F6;

impl Tiling<6, 8> for F6 {
    const G: [[f64; 3]; 8] = [
        [1.0, 0.0, 0.0],
        [-2.0 / 9.0, -2.0 / 9.0, -2.0 / 9.0],
        [-2.0 / 9.0, 2.0 / 9.0, -2.0 / 9.0],
        [1.0 / 90.0, 1.0 / 45.0, 2.0 / 45.0],
        [1.0 / 90.0, -1.0 / 45.0, 2.0 / 45.0],
        [32.0 / 45.0, 16.0 / 45.0, 8.0 / 45.0],
        [32.0 / 45.0, -16.0 / 45.0, 8.0 / 45.0],
        [0.0, 0.0, 1.0],
    ];
    /// About the memory of F(4x4, 3x3)'s 256 tiles per band (64 points per tile against 36).
    const BAND_TILES: usize = 144;
    const SMALL_TILES: usize = 144;

    #[inline(always)]
    fn bt([d0, d1, d2, d3, d4, d5, d6, d7]: [f32; 8]) -> [f32; 8] {
        let (t1, t2) = (d2 + d6 - 4.25 * d4, d1 + d5 - 4.25 * d3);
        let (u1, u2) = (0.25 * d2 + d6 - 1.25 * d4, 0.5 * d1 - 2.5 * d3 + 2.0 * d5);
        let (w1, w2) = (4.0 * d2 + d6 - 5.0 * d4, 2.0 * d1 - 2.5 * d3 + 0.5 * d5);
        [
            d0 - d6 + 5.25 * (d4 - d2),
            t1 + t2,
            t1 - t2,
            u1 + u2,
            u1 - u2,
            w1 + w2,
            w1 - w2,
            d7 - d1 + 5.25 * (d3 - d5),
        ]
    }

    #[inline(always)]
    fn at([m0, m1, m2, m3, m4, m5, m6, m7]: [f32; 8]) -> [f32; 6] {
        let (s12, d12) = (m1 + m2, m1 - m2);
        let (s34, d34) = (m3 + m4, m3 - m4);
        let (s56, d56) = (m5 + m6, m5 - m6);
        [
            m0 + s12 + s34 + s56,
            d12 + 2.0 * d34 + 0.5 * d56,
            s12 + 4.0 * s34 + 0.25 * s56,
            d12 + 8.0 * d34 + 0.125 * d56,
            s12 + 16.0 * s34 + 0.0625 * s56,
            d12 + 32.0 * d34 + 0.03125 * d56 + m7,
        ]
    }

    #[inline(always)]
    fn a([y0, y1, y2, y3, y4, y5]: [f32; 6]) -> [f32; 8] {
        let (e1, o1) = (y0 + y2 + y4, y1 + y3 + y5);
        let (e2, o2) = (y0 + 4.0 * y2 + 16.0 * y4, 2.0 * y1 + 8.0 * y3 + 32.0 * y5);
        let (e3, o3) = (
            y0 + 0.25 * y2 + 0.0625 * y4,
            0.5 * y1 + 0.125 * y3 + 0.03125 * y5,
        );
        [y0, e1 + o1, e1 - o1, e2 + o2, e2 - o2, e3 + o3, e3 - o3, y5]
    }
}

/// `out = conv(x, weight) + bias` for a convolution [`super::winograd4`] computes.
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
    winograd_tiled::conv2d::<6, 8, F6>(x, weight, bias, shape)
}

/// `d loss / d weight` of a convolution [`super::winograd4`] computes, from `d loss / d out`.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `grad [B, C_out, OH, OW]` -> `[C_out, C_in, 3, 3]`, row-major.
pub(super) fn weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    winograd_tiled::weight_grad::<6, 8, F6>(x, grad, shape)
}
