//! Winograd's F(4, 5) along one axis, for the 1x5 and 5x1 stride-1 convolutions (RAFT's
//! separable ConvGRU, whose six such layers are about a third of its work): each four outputs
//! along the kernel's axis from their eight inputs with 8 multiplications per (input, output)
//! channel pair instead of 20.
//!
//! It interpolates at 0, 1, -1, 2, -2, 1/2, -1/2 and infinity (the points of F(6x6, 3x3)):
//! `B^T` is `[8, 8]`, `G` `[8, 5]` and `A^T` `[4, 8]`, derived by Toom-Cook in exact rational
//! arithmetic and checked against the definition before they were written here. A 1x5
//! kernel's tiles are 1x4 outputs from a 1x8 patch, a 5x1 kernel's 4x1 from an 8x1 patch;
//! both run on the shared driver ([`super::forward`]): per band of tile rows `V = B^T d`, 8
//! gemms `M_xi = U_xi V_xi` over the channels with `U = G g` (in f64), and `Y = A^T M`.
//! Forward only: the weight gradient of such a layer stays on the shifted-band gemms
//! ([`crate::dispatch`]); its input gradient, a forward 1x5 or 5x1 convolution, comes here.
//!
//! Its transforms multiply by up to 8 and 21/4, along one axis only: relative to the largest
//! output it rounds ~1e-6 (tested against the definition).

use std::mem::MaybeUninit;
use std::ops::Range;

use super::{Tiling, by_lanes, point_rows, split_phases};
use crate::padding::PaddedImage;
use crate::shape::ConvShape;

/// Fewest input channels for which the dispatch takes a convolution.
pub const MIN_CHANNELS: usize = 32;

/// Fewest output tiles (of four outputs, over the batch) for which the dispatch takes a
/// convolution.
pub const MIN_TILES: usize = 128;

/// The axis a kernel of [`fits`] lies along.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// A 1x5 kernel: along each row.
    Row,
    /// A 5x1 kernel: along each column.
    Column,
}

/// The axis of `shape`'s kernel, when it is 1x5 or 5x1.
pub fn axis(shape: &ConvShape) -> Option<Axis> {
    match shape.kernel {
        [1, 5] => Some(Axis::Row),
        [5, 1] => Some(Axis::Column),
        _ => None,
    }
}

/// Whether the dispatch ([`crate::dispatch`]) takes this convolution: one it [`fits`] with at
/// least [`MIN_TILES`] output tiles over the batch.
pub fn applies(shape: &ConvShape) -> bool {
    let [batch, ..] = shape.input;
    fits(shape)
        && shape.output().is_some_and(|[_, _, oh, ow]| {
            let tiles = match axis(shape) {
                Some(Axis::Row) => oh * ow.div_ceil(4),
                _ => oh.div_ceil(4) * ow,
            };
            batch * tiles >= MIN_TILES
        })
}

/// Whether [`conv2d`] computes this convolution: 1x5 or 5x1, stride 1, no dilation, at least
/// [`MIN_CHANNELS`] input channels, an output.
pub fn fits(shape: &ConvShape) -> bool {
    axis(shape).is_some()
        && shape.stride == [1, 1]
        && shape.dilation == [1, 1]
        && shape.input[1] >= MIN_CHANNELS
        && shape.output().is_some()
}

/// `G`, `[8, 5]`: row `i` is `(1, p_i, p_i^2, p_i^3, p_i^4) / prod_{l != i} (p_i - p_l)` for
/// the finite points `p = 0, 1, -1, 2, -2, 1/2, -1/2`, and `(0, 0, 0, 0, 1)` for infinity.
const G: [[f64; 5]; 8] = [
    [-1.0, 0.0, 0.0, 0.0, 0.0],
    [-2.0 / 9.0, -2.0 / 9.0, -2.0 / 9.0, -2.0 / 9.0, -2.0 / 9.0],
    [-2.0 / 9.0, 2.0 / 9.0, -2.0 / 9.0, 2.0 / 9.0, -2.0 / 9.0],
    [1.0 / 90.0, 1.0 / 45.0, 2.0 / 45.0, 4.0 / 45.0, 8.0 / 45.0],
    [1.0 / 90.0, -1.0 / 45.0, 2.0 / 45.0, -4.0 / 45.0, 8.0 / 45.0],
    [32.0 / 45.0, 16.0 / 45.0, 8.0 / 45.0, 4.0 / 45.0, 2.0 / 45.0],
    [
        32.0 / 45.0,
        -16.0 / 45.0,
        8.0 / 45.0,
        -4.0 / 45.0,
        2.0 / 45.0,
    ],
    [0.0, 0.0, 0.0, 0.0, 1.0],
];

/// `B^T d` for one patch `d` of eight values.
#[inline(always)]
fn bt([d0, d1, d2, d3, d4, d5, d6, d7]: [f32; 8]) -> [f32; 8] {
    let a = d2 - 4.25 * d4 + d6;
    let b = d1 - 4.25 * d3 + d5;
    let c = 0.25 * d2 - 1.25 * d4 + d6;
    let e = 0.5 * d1 - 2.5 * d3 + 2.0 * d5;
    let f = 4.0 * d2 - 5.0 * d4 + d6;
    let h = 2.0 * d1 - 2.5 * d3 + 0.5 * d5;
    [
        d6 - d0 + 5.25 * (d2 - d4),
        a + b,
        a - b,
        c + e,
        c - e,
        f + h,
        f - h,
        d7 - d1 + 5.25 * (d3 - d5),
    ]
}

/// `A^T m` for one column `m` of eight values: `A^T` is `[4, 8]`, row `j` the powers `p^j` of
/// the finite points, then `(0, 0, 0, 1)` for infinity.
#[inline(always)]
fn at([m0, m1, m2, m3, m4, m5, m6, m7]: [f32; 8]) -> [f32; 4] {
    let (s12, d12) = (m1 + m2, m1 - m2);
    let (s34, d34) = (m3 + m4, m3 - m4);
    let (s56, d56) = (m5 + m6, m5 - m6);
    [
        m0 + s12 + s34 + s56,
        d12 + 2.0 * d34 + 0.5 * d56,
        s12 + 4.0 * s34 + 0.25 * s56,
        d12 + 8.0 * d34 + 0.125 * d56 + m7,
    ]
}

/// `U = G g` for every (output, input) channel pair, as 8 matrices `[C_out, C_in]` (computed
/// in f64): per output channel `[8, C_in]` (one task each), then copied row by row into
/// place. Both axes' kernels hold their five taps contiguously, so one transform serves both.
///
/// A weight used for many inputs is transformed once and given to [`forward`].
pub fn transform_kernels(weight: &[f32], c_out: usize, c_in: usize) -> Vec<f32> {
    super::transform_kernels(weight, [c_out, c_in], [5, 8], kernel_rows)
}

/// `U = G g` of one output channel's kernels `g [C_in, 5]` into `dst [8, C_in]`, in f64.
fn kernel_rows(g: &[f32], c_in: usize, dst: &mut [f32]) {
    for (c, taps) in g.chunks_exact(5).enumerate() {
        for (i, gi) in G.iter().enumerate() {
            let u: f64 = gi.iter().zip(taps).map(|(&gk, &t)| gk * t as f64).sum();
            dst[i * c_in + c] = u as f32;
        }
    }
}

/// Tiles per band of tile rows on a larger image (the gemms' width). On RAFT's 32x56 map 64,
/// 128 and 256 make the same four bands of the 448 tiles, and measured the same.
const BAND_TILES: usize = 128;

/// Fewer tiles than this per image make [`conv2d`] take the image as one band with its 8 gemms
/// in parallel.
const SMALL_TILES: usize = 256;

/// `out = conv(x, weight) + bias` for a convolution that [`fits`].
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, 1, 5]` or `[C_out, C_in, 5, 1]`, `bias [C_out]`,
/// all row-major; returns `[B, C_out, OH, OW]` row-major.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    let u = transform_kernels(weight, shape.c_out, shape.input[1]);
    forward(x, &u, bias, shape)
}

/// [`conv2d`] with the kernels already transformed, `u = transform_kernels(weight, C_out,
/// C_in)`. Panics when the shape does not [`fit`](fits).
pub fn forward(x: &[f32], u: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    let axis = axis(shape).expect("a 1x5 or 5x1 kernel");
    let tiling = Tiling {
        tile: match axis {
            Axis::Row => [1, 4],
            Axis::Column => [4, 1],
        },
        points: 8,
        band_tiles: BAND_TILES,
        small_tiles: SMALL_TILES,
        work: match axis {
            Axis::Row => |tw| 8 * (tw + 1),
            Axis::Column => |tw| 8 * tw,
        },
    };
    match axis {
        Axis::Row => super::forward(x, u, bias, shape, &tiling, row_input, row_output),
        Axis::Column => super::forward(x, u, bias, shape, &tiling, column_input, column_output),
    }
}

/// `V = B^T d` of `tw` tiles whose patches' eight values lie in `patch` (value `k` of tile `tx`
/// at `patch[k][tx]`), written at `off` of each of the eight points' parts `v[xi]`: the tail
/// both axes' input transforms share (inlined into their vectorised bodies).
#[inline(always)]
fn transform_into(patch: [&[f32]; 8], v: &mut [&mut [f32]], off: usize, tw: usize) {
    by_lanes(patch, point_rows(v, off, tw), tw, bt);
}

widest! {
    /// `V = B^T d` for the 1x4 tiles of rows `r0..r1` of one image `[C_in, H, W]`, read padded
    /// (the patch of tile `(ty, tx)` is padded row `ty`, columns `4 tx .. 4 tx + 7`), of
    /// `channels`, into the 8 points' parts `v[xi] [channels.len(), (r1 - r0) tw]`; `work` is
    /// scratch of `8 (tw + 1)` values.
    ///
    /// Each row is copied out padded and split into its four column phases (columns `4 j + r`),
    /// so that `B^T` is a loop along the row with unit stride.
    fn row_input(
        image: PaddedImage<'_>,
        channels: Range<usize>,
        tw: usize,
        r0: usize,
        r1: usize,
        v: &mut [&mut [f32]],
        work: &mut [f32],
    ) {
        let tiles = (r1 - r0) * tw;
        let n = tw + 1;
        let (row, phases) = work[..8 * n].split_at_mut(4 * n);
        let (p01, p23) = phases.split_at_mut(2 * n);
        let (p0, p1) = p01.split_at_mut(n);
        let (p2, p3) = p23.split_at_mut(n);
        let c0 = channels.start;
        for c in channels {
            for ty in r0..r1 {
                image.copy_row(c, ty, row);
                split_phases(&row[..4 * n], [&mut *p0, &mut *p1, &mut *p2, &mut *p3]);
                // Columns 4 tx .. 4 tx + 7 are the four phases at tx, then at tx + 1.
                let patch = [&*p0, &*p1, &*p2, &*p3, &p0[1..], &p1[1..], &p2[1..], &p3[1..]];
                transform_into(patch, v, (c - c0) * tiles + (ty - r0) * tw, tw);
            }
        }
    }
}

widest! {
    /// `Y = A^T M` for output channel `co` of a band of 1x4 tiles: `m [8, C_out, band_rows tw]`
    /// into `dst`, the band's `rows` output rows of that channel (of `ow` each), plus `add`.
    fn row_output(
        m: &[f32],
        co: usize,
        c_out: usize,
        tiles: usize,
        tw: usize,
        band_rows: usize,
        ow: usize,
        rows: usize,
        add: f32,
        dst: &mut [MaybeUninit<f32>],
        _work: &mut [f32],
    ) {
        let full = ow / 4;
        for y in 0..band_rows.min(rows) {
            let g = |xi: usize| {
                let start = (xi * c_out + co) * tiles + y * tw;
                &m[start..start + tw]
            };
            let (m0, m1, m2, m3) = (g(0), g(1), g(2), g(3));
            let (m4, m5, m6, m7) = (g(4), g(5), g(6), g(7));
            let out = &mut dst[y * ow..(y + 1) * ow];
            let (quads, rest) = out.as_chunks_mut::<4>();
            for (tx, q) in quads[..full].iter_mut().enumerate() {
                let y4 = at([m0[tx], m1[tx], m2[tx], m3[tx], m4[tx], m5[tx], m6[tx], m7[tx]]);
                *q = y4.map(|v| MaybeUninit::new(v + add));
            }
            // The tile partly past the right edge (when ow is no multiple of 4).
            if !rest.is_empty() {
                let tx = full;
                let y4 = at([m0[tx], m1[tx], m2[tx], m3[tx], m4[tx], m5[tx], m6[tx], m7[tx]]);
                for (o, v) in rest.iter_mut().zip(y4) {
                    *o = MaybeUninit::new(v + add);
                }
            }
        }
    }
}

widest! {
    /// `V = B^T d` for the 4x1 tiles of tile rows `r0..r1` of one image `[C_in, H, W]`, read
    /// padded (the patch of tile `(ty, tx)` is padded rows `4 ty .. 4 ty + 7`, column `tx`),
    /// of `channels`, into the 8 points' parts `v[xi] [channels.len(), (r1 - r0) tw]`; `work`
    /// is scratch of `8 tw` values.
    fn column_input(
        image: PaddedImage<'_>,
        channels: Range<usize>,
        tw: usize,
        r0: usize,
        r1: usize,
        v: &mut [&mut [f32]],
        work: &mut [f32],
    ) {
        let tiles = (r1 - r0) * tw;
        let lines = &mut work[..8 * tw];
        let c0 = channels.start;
        for c in channels {
            for ty in r0..r1 {
                for (k, line) in lines.chunks_exact_mut(tw).enumerate() {
                    image.copy_row(c, 4 * ty + k, line);
                }
                let patch = std::array::from_fn(|k| &lines[k * tw..(k + 1) * tw]);
                transform_into(patch, v, (c - c0) * tiles + (ty - r0) * tw, tw);
            }
        }
    }
}

widest! {
    /// `Y = A^T M` for output channel `co` of a band of 4x1 tiles: `m [8, C_out, band_rows tw]`
    /// into `dst`, the band's `rows` output rows of that channel (of `ow = tw` each), plus `add`.
    fn column_output(
        m: &[f32],
        co: usize,
        c_out: usize,
        tiles: usize,
        tw: usize,
        band_rows: usize,
        ow: usize,
        rows: usize,
        add: f32,
        dst: &mut [MaybeUninit<f32>],
        _work: &mut [f32],
    ) {
        for r in 0..band_rows {
            let g = |xi: usize| {
                let start = (xi * c_out + co) * tiles + r * tw;
                &m[start..start + ow]
            };
            let (m0, m1, m2, m3) = (g(0), g(1), g(2), g(3));
            let (m4, m5, m6, m7) = (g(4), g(5), g(6), g(7));
            // The band's last tile row may reach past the output (rows no multiple of 4).
            let present = (rows - 4 * r).min(4);
            let block = &mut dst[4 * r * ow..(4 * r + present) * ow];
            if present == 4 {
                let (o0, rest) = block.split_at_mut(ow);
                let (o1, rest) = rest.split_at_mut(ow);
                let (o2, o3) = rest.split_at_mut(ow);
                for x in 0..ow {
                    let y4 = at([m0[x], m1[x], m2[x], m3[x], m4[x], m5[x], m6[x], m7[x]]);
                    o0[x] = MaybeUninit::new(y4[0] + add);
                    o1[x] = MaybeUninit::new(y4[1] + add);
                    o2[x] = MaybeUninit::new(y4[2] + add);
                    o3[x] = MaybeUninit::new(y4[3] + add);
                }
            } else {
                for x in 0..ow {
                    let y4 = at([m0[x], m1[x], m2[x], m3[x], m4[x], m5[x], m6[x], m7[x]]);
                    for (l, v) in y4[..present].iter().enumerate() {
                        block[l * ow + x] = MaybeUninit::new(v + add);
                    }
                }
            }
        }
    }
}
