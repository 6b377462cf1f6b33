//! Winograd's F(2x2, 5x5) for the 5x5 stride-1 convolutions (the LPIPS AlexNet's conv2, and its
//! input gradient when training on the AlexNet taps): each 2x2 block of outputs from its 6x6
//! input patch with 36 multiplications per (input, output) channel pair instead of 100.
//!
//! It interpolates at the points of F(4x4, 3x3) ([`super::f4`]), 0, 1, -1, 2, -2 and infinity,
//! so its input transform `B^T` is that form's; `G` is `[6, 5]` and `A^T` `[2, 6]` (the rows of
//! F(4x4, 3x3)'s `A^T` for powers 0 and 1, the point at infinity moved to the second). Same
//! scheme as the other forms: per band of tile rows `V = B^T d B`, 36 gemms `M_xi = U_xi V_xi`
//! over the channels with `U = G g G^T` (in f64), and `Y = A^T M A`. Forward only: the weight
//! gradient of a 5x5 layer stays on the shifted-band gemms ([`crate::dispatch`]).
//!
//! Its transforms multiply by up to 5 and 16/24, as F(4x4, 3x3)'s do: relative to the largest
//! output it rounds ~1e-6..1e-5 (tested against the definition).

use std::mem::MaybeUninit;
use std::ops::Range;

use super::f4::bt;
use super::{Tiling, by_lanes, point_rows};
use crate::padding::PaddedImage;
use crate::shape::ConvShape;

/// Fewest input channels for which the dispatch takes a convolution.
pub const MIN_CHANNELS: usize = 32;

/// Fewest 2x2 output tiles (over the batch) for which the dispatch takes a convolution.
pub const MIN_TILES: usize = 256;

/// Whether the dispatch ([`crate::dispatch`]) takes this convolution: one it [`fits`] with at
/// least [`MIN_TILES`] output tiles over the batch.
pub fn applies(shape: &ConvShape) -> bool {
    let [batch, ..] = shape.input;
    fits(shape)
        && shape
            .output()
            .is_some_and(|[_, _, oh, ow]| batch * oh.div_ceil(2) * ow.div_ceil(2) >= MIN_TILES)
}

/// Whether [`conv2d`] computes this convolution: 5x5, stride 1, no dilation, at least
/// [`MIN_CHANNELS`] input channels, an output.
pub fn fits(shape: &ConvShape) -> bool {
    shape.kernel == [5, 5]
        && shape.stride == [1, 1]
        && shape.dilation == [1, 1]
        && shape.input[1] >= MIN_CHANNELS
        && shape.output().is_some()
}

/// `G`, `[6, 5]`: row `i` is `f_i (1, p_i, p_i^2, p_i^3, p_i^4)` for the finite points
/// `p = 0, 1, -1, 2, -2` (`f` as in F(4x4, 3x3)'s `G`), and `(0, 0, 0, 0, 1)` for infinity.
const G: [[f64; 5]; 6] = [
    [0.25, 0.0, 0.0, 0.0, 0.0],
    [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
    [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
    [1.0 / 24.0, 2.0 / 24.0, 4.0 / 24.0, 8.0 / 24.0, 16.0 / 24.0],
    [
        1.0 / 24.0,
        -2.0 / 24.0,
        4.0 / 24.0,
        -8.0 / 24.0,
        16.0 / 24.0,
    ],
    [0.0, 0.0, 0.0, 0.0, 1.0],
];

/// `A^T m` for one column `m` of six values: `A^T = [[1, 1, 1, 1, 1, 0], [0, 1, -1, 2, -2, 1]]`.
#[inline(always)]
fn at([m0, m1, m2, m3, m4, m5]: [f32; 6]) -> [f32; 2] {
    [m0 + m1 + m2 + m3 + m4, m1 - m2 + 2.0 * (m3 - m4) + m5]
}

/// `U = G g G^T` for every (output, input) channel pair, as 36 matrices `[C_out, C_in]`
/// (computed in f64): per output channel `[36, C_in]` (one task each), then copied row by row
/// into place.
///
/// A weight used for many inputs is transformed once and given to [`forward`].
pub fn transform_kernels(weight: &[f32], c_out: usize, c_in: usize) -> Vec<f32> {
    super::transform_kernels(weight, [c_out, c_in], [25, 36], kernel_rows)
}

/// Input channels per step of [`kernel_rows`] (its working arrays, on the stack).
const LANES: usize = 16;

widest! {
    /// `U = G g G^T` of one output channel's kernels `g [C_in, 5, 5]` into `dst [36, C_in]`,
    /// in f64, along the input channels so that it vectorises.
    fn kernel_rows(g: &[f32], c_in: usize, dst: &mut [f32]) {
        for c0 in (0..c_in).step_by(LANES) {
            let n = LANES.min(c_in - c0);
            let mut taps = [[0.0f64; LANES]; 25];
            for (q, plane) in taps.iter_mut().enumerate() {
                for (l, v) in plane[..n].iter_mut().enumerate() {
                    *v = g[(c0 + l) * 25 + q] as f64;
                }
            }
            // T = G g: [6, 5] per channel.
            let mut t = [[[0.0f64; LANES]; 5]; 6];
            for (i, row) in t.iter_mut().enumerate() {
                for (c, tc) in row.iter_mut().enumerate() {
                    for (k, &gik) in G[i].iter().enumerate() {
                        let tap = &taps[k * 5 + c];
                        for l in 0..LANES {
                            tc[l] += gik * tap[l];
                        }
                    }
                }
            }
            for (i, ti) in t.iter().enumerate() {
                for (j, gj) in G.iter().enumerate() {
                    let out = &mut dst[(i * 6 + j) * c_in + c0..(i * 6 + j) * c_in + c0 + n];
                    for (l, o) in out.iter_mut().enumerate() {
                        let mut u = 0.0f64;
                        for c in 0..5 {
                            u += ti[c][l] * gj[c];
                        }
                        *o = u as f32;
                    }
                }
            }
        }
    }
}

/// Tiles per band of tile rows on a larger image (the gemms' width). Measured here on the LPIPS
/// conv2 of a 384x512 pair (64 -> 192 at 47x63, 768 tiles per image), kernels transformed
/// before: bands of 32 tiles 9.8-10.2 ms, 64 9.9-10.0, 128 12.0-12.2, the image as one band
/// 14.1 (its 36 x 192 x 768 products, 21 MB per image, spill out of the cache).
const BAND_TILES: usize = 64;

/// Fewer tiles than this per image make [`conv2d`] take the image as one band with its 36 gemms
/// in parallel.
const SMALL_TILES: usize = 256;

/// `out = conv(x, weight) + bias` for a convolution that [`fits`].
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, 5, 5]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    let u = transform_kernels(weight, shape.c_out, shape.input[1]);
    forward(x, &u, bias, shape)
}

/// [`conv2d`] with the kernels already transformed, `u = transform_kernels(weight, C_out,
/// C_in)`.
pub fn forward(x: &[f32], u: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    // 2x2 outputs from 6x6 patches of the padded image.
    let tiling = Tiling {
        tile: [2, 2],
        points: 36,
        band_tiles: BAND_TILES,
        small_tiles: SMALL_TILES,
        work: |tw| 26 * (tw + 2),
    };
    super::forward(
        x,
        u,
        bias,
        shape,
        &tiling,
        transform_input,
        transform_output,
    )
}

widest! {
    /// `V = B^T d B` for the tiles of tile rows `r0..r1` of one image `[C_in, H, W]`, read
    /// padded (the patch of tile `(ty, tx)` is padded rows `2 ty .. 2 ty + 5`, columns
    /// `2 tx .. 2 tx + 5`), of `channels`, into the 36 points' parts
    /// `v[xi] [channels.len(), (r1 - r0) tw]`; `work` is scratch of `26 (tw + 2)` values.
    ///
    /// Each of the six input rows of a tile row is copied out padded and split into its even
    /// and odd columns, so that `B^T` over the rows and `B` over the columns are loops along a
    /// row with unit stride.
    fn transform_input(
        image: PaddedImage<'_>,
        channels: Range<usize>,
        tw: usize,
        r0: usize,
        r1: usize,
        v: &mut [&mut [f32]],
        work: &mut [f32],
    ) {
        let tiles = (r1 - r0) * tw;
        let n = tw + 2;
        let (row, rest) = work[..26 * n].split_at_mut(2 * n);
        let (phases, combos) = rest.split_at_mut(12 * n);
        let c0 = channels.start;
        for c in channels {
            for ty in r0..r1 {
                // phases[(2 k + r) n + j] = padded row 2 ty + k, column 2 j + r.
                for k in 0..6 {
                    image.copy_row(c, 2 * ty + k, row);
                    let (even, odd) = phases[2 * k * n..(2 * k + 2) * n].split_at_mut(n);
                    for ((e, o), pair) in even.iter_mut().zip(odd.iter_mut()).zip(row.chunks_exact(2)) {
                        (*e, *o) = (pair[0], pair[1]);
                    }
                }
                // B^T over the rows: combos[(2 i + r) n + j].
                for r in 0..2 {
                    let p = |k: usize| &phases[(2 * k + r) * n..(2 * k + r + 1) * n];
                    let (p0, p1, p2, p3, p4, p5) = (p(0), p(1), p(2), p(3), p(4), p(5));
                    let mut outs = combos.chunks_exact_mut(n).skip(r).step_by(2);
                    let mut next = || outs.next().expect("six combinations");
                    let (o0, o1, o2, o3, o4, o5) = (next(), next(), next(), next(), next(), next());
                    by_lanes([p0, p1, p2, p3, p4, p5], [o0, o1, o2, o3, o4, o5], n, bt);
                }
                // B over the columns: columns 2 tx .. 2 tx + 5 are the even and odd columns at
                // tx, tx + 1 and tx + 2.
                let off = (c - c0) * tiles + (ty - r0) * tw;
                for i in 0..6 {
                    let (e, o) = combos[2 * i * n..(2 * i + 2) * n].split_at(n);
                    let (q0, q1, q2, q3, q4, q5) =
                        (&e[..tw], &o[..tw], &e[1..=tw], &o[1..=tw], &e[2..], &o[2..]);
                    let [d0, d1, d2, d3, d4, d5] = point_rows(&mut v[i * 6..], off, tw);
                    by_lanes([q0, q1, q2, q3, q4, q5], [d0, d1, d2, d3, d4, d5], tw, bt);
                }
            }
        }
    }
}

widest! {
    /// `Y = A^T M A` for output channel `co` of a band: `m [36, C_out, band_rows tw]` into
    /// `dst`, the band's `rows` output rows of that channel (of `ow` each), plus `add`; `work`
    /// is scratch of at least `12 tw` values.
    fn transform_output(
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
        work: &mut [f32],
    ) {
        let full = ow / 2;
        for r in 0..band_rows {
            let base = r * tw;
            let g = |xi: usize| {
                let start = (xi * c_out + co) * tiles + base;
                &m[start..start + tw]
            };
            // A^T over the rows: s[(l * 6 + j) tw + tx] for output row l of the tile.
            let (s0, s1) = work[..12 * tw].split_at_mut(6 * tw);
            for j in 0..6 {
                let (m0, m1, m2, m3, m4, m5) = (g(j), g(6 + j), g(12 + j), g(18 + j), g(24 + j), g(30 + j));
                let (a, b) = (&mut s0[j * tw..(j + 1) * tw], &mut s1[j * tw..(j + 1) * tw]);
                by_lanes([m0, m1, m2, m3, m4, m5], [a, b], tw, at);
            }
            // A over the columns, written out interleaved (columns 2 tx, 2 tx + 1).
            for (l, t) in [&*s0, &*s1].into_iter().enumerate() {
                let y = 2 * r + l;
                if y >= rows {
                    break;
                }
                let col = |j: usize| &t[j * tw..(j + 1) * tw];
                let (t0, t1, t2, t3, t4, t5) = (col(0), col(1), col(2), col(3), col(4), col(5));
                let out = &mut dst[y * ow..(y + 1) * ow];
                let (pairs, last) = out.split_at_mut(2 * full);
                for (tx, p) in pairs.chunks_exact_mut(2).enumerate() {
                    let y2 = at([t0[tx], t1[tx], t2[tx], t3[tx], t4[tx], t5[tx]]);
                    p[0] = MaybeUninit::new(y2[0] + add);
                    p[1] = MaybeUninit::new(y2[1] + add);
                }
                // The tile partly past the right edge (an odd ow).
                if let Some(x) = last.first_mut() {
                    let tx = full;
                    let y2 = at([t0[tx], t1[tx], t2[tx], t3[tx], t4[tx], t5[tx]]);
                    *x = MaybeUninit::new(y2[0] + add);
                }
            }
        }
    }
}
