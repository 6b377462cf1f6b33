//! Winograd's F(4x4, 3x3) for the 3x3 stride-1 convolutions with 32 or more input channels:
//! each 4x4 block of outputs from its 6x6 input patch with 36 multiplications per (input,
//! output) channel pair instead of 144 (F(2x2, 3x3), [`super::f2`], needs 64 for the same
//! outputs). Same scheme as
//! F(2x2, 3x3): per band of tile rows the input transform `V = B^T d B`, 36 gemms
//! `M_xi = U_xi V_xi` over the channels with `U = G g G^T`, and `Y = A^T M A`, with the
//! interpolation points 0, 1, -1, 2, -2 (Lavin & Gray, CVPR 2016). The weight gradient
//! ([`weight_grad`]) runs the same tiling transposed.
//!
//! Its transforms multiply by 2, 4, 5, 8 and by 1/6, 1/12, 1/24, so its rounding error is
//! larger: relative to the largest output ~1e-6..1e-5 where F(2x2, 3x3) gives ~5e-7 (tested
//! against the definition; the SLR parity intermediates moved from <= 2.9e-6 to <= 3.5e-6).
//! Training uses it from [`MIN_CHANNELS`] input channels on images of at least [`MIN_TILES`]
//! tiles, inference (which keeps each weight's transformed kernel, `model::cpu`) from
//! [`KEPT_MIN_TILES`] (`SLR_CPU_KERNELS=winograd2` keeps F(2x2, 3x3) everywhere). Training
//! with it converges as with F(2x2, 3x3): on the CPU presets' synthetic clips (seed 0) the
//! held-out L1 fell by 33% / 28% / 27% (fluid / background / joint) against 35% / 28% / 26%,
//! and by 32% / 28% / 29% once it took the 32-channel layers too. (Before small images went
//! to F(2x2, 3x3), the joint preset had reached only -19% with it.)

use std::mem::MaybeUninit;

use rayon::prelude::*;

use std::ops::Range;

use super::{Tiling, by_lanes, point_parts, point_rows, split_phases, weight_gemms};
use crate::bands::sum_over_bands;
use crate::padding::PaddedImage;
use crate::scratch;
use crate::shape::ConvShape;

/// Fewest input channels for which [`conv2d`] and [`weight_grad`] take a convolution
/// (measured here: 64->64 at 256x256 as the input gradient 53 -> 39 ms against F(2x2, 3x3),
/// 128->128 184 -> 125 ms; 32->32 at 256x256, which went to im2col before, forward 17-21 ->
/// 8-10 ms, training forward + both gradients 85 -> 48 ms, 32->64 112-134 -> 71-86 ms).
pub const MIN_CHANNELS: usize = 32;

/// Tiles per band of tile rows (the gemms' width). A band's `V` is `36 C_in` values a tile,
/// 4.7 MB at 256 tiles of 128 channels, past the core's L2; 64 tiles keep it near there.
/// Measured here (`kernels --example f4_layers`, interleaved, medians of 21-31, kernels
/// kept): 128 -> 32 at 128x128 5.9 -> 4.1-4.5 ms, 128 -> 64 at 128x128 7.1-11.9 -> 6.2-7.5 ms,
/// 64 -> 2 at 256x256 3.5-4.4 -> 3.1-3.3 ms; 32 and 16 the same as 64; 512 -> 128 at 32x32
/// and 256 -> 256 at 64x64 unchanged (before 2026-12-24: 256, "128 measured the same, 512 5%
/// slower").
/// Since 2026-12-24 (on a Zen 5 with 1 MiB of L2 a core and AVX-512 gemm): 128. A band is
/// whole tile rows, so 64 tiles took one row of 37 tiles at 148x148, gemms too narrow: 64 -> 64
/// at 148x148 (Depth Anything's neck) 2.79-2.84 -> 2.24-2.25 ms, 48 -> 64 2.23-2.25 -> 1.82-1.83
/// ms (`model --example conv_sizes`, two rounds of 64, 128, 256); the layers of `f4_layers`
/// the same within their noise (vgg19 64 -> 64 at 256x256 6.8-7.0 -> 6.5-6.7 ms).
const BAND_TILES: usize = 128;

/// Whether [`conv2d`] takes this convolution: one it [`fits`] with at least [`MIN_TILES`]
/// output tiles over the batch.
pub fn applies(shape: &ConvShape) -> bool {
    let [batch, ..] = shape.input;
    fits(shape)
        && shape
            .output()
            .is_some_and(|[_, _, oh, ow]| batch * oh.div_ceil(4) * ow.div_ceil(4) >= MIN_TILES)
}

/// Whether [`conv2d`] and [`weight_grad`] compute this convolution: 3x3, stride 1, no
/// dilation, at least [`MIN_CHANNELS`] input channels, an output.
pub fn fits(shape: &ConvShape) -> bool {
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

/// Fewest 4x4 output tiles for which the dispatch takes a convolution whose transformed kernel
/// the caller keeps ([`crate::dispatch::kept_algorithm`]): without the per-call kernel
/// transform it is the faster form down to small images. Measured here, kernels transformed
/// before, against F(2x2, 3x3): 256->256 at 32x32 (64 tiles) 3.1 against 4.2 ms, at 16x16
/// (16 tiles) 1.13 against 1.17; 384->256 at 23x31, batch 2 (96 tiles) 5.8-6.0 against 8.4;
/// 128->128 at 20x20, batch 2 (50 tiles) 0.77 against 0.94.
pub const KEPT_MIN_TILES: usize = 16;

/// [`applies`] for a caller that keeps the transformed kernel: from [`KEPT_MIN_TILES`] tiles.
pub fn applies_kept(shape: &ConvShape) -> bool {
    let [batch, ..] = shape.input;
    fits(shape)
        && shape
            .output()
            .is_some_and(|[_, _, oh, ow]| batch * oh.div_ceil(4) * ow.div_ceil(4) >= KEPT_MIN_TILES)
}

/// `G`, `[6, 3]`.
const G: [[f64; 3]; 6] = [
    [0.25, 0.0, 0.0],
    [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
    [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
    [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
    [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
    [0.0, 0.0, 1.0],
];

/// `B^T d` for one column `d` of six values.
#[inline(always)]
pub(super) fn bt([d0, d1, d2, d3, d4, d5]: [f32; 6]) -> [f32; 6] {
    [
        4.0 * d0 - 5.0 * d2 + d4,
        d3 + d4 - 4.0 * (d1 + d2),
        d4 - d3 + 4.0 * (d1 - d2),
        d4 - d2 + 2.0 * (d3 - d1),
        d4 - d2 + 2.0 * (d1 - d3),
        4.0 * d1 - 5.0 * d3 + d5,
    ]
}

/// `A^T m` for one column `m` of six values.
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

/// `U = G g G^T` for every (output, input) channel pair, as 36 matrices `[C_out, C_in]`
/// (computed in f64): per output channel `[36, C_in]` (one task each), then copied row by row
/// into place.
///
/// A weight used for many inputs is transformed once and given to [`forward`].
pub fn transform_kernels(weight: &[f32], c_out: usize, c_in: usize) -> Vec<f32> {
    super::transform_kernels(weight, [c_out, c_in], [9, 36], kernel_rows)
}

/// Input channels per step of [`kernel_rows`] and [`back_transform_rows`] (their working
/// arrays, on the stack).
const LANES: usize = 32;

widest! {
    /// `U = G g G^T` of one output channel's kernels `g [C_in, 3, 3]` into `dst [36, C_in]`,
    /// along the input channels so that it vectorises.
    fn kernel_rows(g: &[f32], c_in: usize, dst: &mut [f32]) {
        for c0 in (0..c_in).step_by(LANES) {
            let n = LANES.min(c_in - c0);
            let mut taps = [[0.0f64; LANES]; 9];
            for (q, plane) in taps.iter_mut().enumerate() {
                for (l, v) in plane[..n].iter_mut().enumerate() {
                    *v = g[(c0 + l) * 9 + q] as f64;
                }
            }
            // T = G g: [6, 3] per channel.
            let mut t = [[[0.0f64; LANES]; 3]; 6];
            for (i, row) in t.iter_mut().enumerate() {
                for (c, tc) in row.iter_mut().enumerate() {
                    let (g0, g1, g2) = (&taps[c], &taps[3 + c], &taps[6 + c]);
                    for l in 0..LANES {
                        tc[l] = G[i][0] * g0[l] + G[i][1] * g1[l] + G[i][2] * g2[l];
                    }
                }
            }
            for i in 0..6 {
                for j in 0..6 {
                    let out = &mut dst[(i * 6 + j) * c_in + c0..(i * 6 + j) * c_in + c0 + n];
                    let [t0, t1, t2] = &t[i];
                    for (l, o) in out.iter_mut().enumerate() {
                        *o = (t0[l] * G[j][0] + t1[l] * G[j][1] + t2[l] * G[j][2]) as f32;
                    }
                }
            }
        }
    }
}

/// `out = conv(x, weight) + bias` for a convolution that [`applies`].
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, 3, 3]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    let u = transform_kernels(weight, shape.c_out, shape.input[1]);
    forward(x, &u, bias, shape)
}

/// [`conv2d`] with the kernels already transformed, `u = transform_kernels(weight, C_out,
/// C_in)`.
pub fn forward(x: &[f32], u: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    // 4x4 outputs from 6x6 patches of the padded image.
    let tiling = Tiling {
        tile: [4, 4],
        points: 36,
        band_tiles: BAND_TILES,
        small_tiles: SMALL_TILES,
        work: |tw| 56 * (tw + 1),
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

/// Fewer tiles than this per image make [`conv2d`] take the image as one band with its 36
/// gemms in parallel (four bands of a few tiles each would pack all of `U` for gemms a few
/// tiles wide). Measured here: 256->256 at 32x32 17.3 -> 15.8 ms, at 48x48 21.7 -> 22.6 (noise);
/// at 64x64 (256 tiles) the bands are faster, 33 against 36 ms.
const SMALL_TILES: usize = 256;

/// `d loss / d weight` of a convolution that [`applies`], from `d loss / d out`: the tiling
/// transposed, `dW = G^T (sum over tiles of (A dY A^T) . (B^T d B)) G` (as
/// [`super::f2::weight_grad`] for F(2x2, 3x3)): per band of tile rows the forward's input
/// transform, the output gradient's `P = A dY A^T`, and 36 gemms `M_xi += P_xi V_xi^T` over the
/// band's tiles; bands summed by [`sum_over_bands`] (fixed workers, fixed
/// order), the back transform in f64.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `grad [B, C_out, OH, OW]` -> `[C_out, C_in, 3, 3]`, row-major.
pub fn weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let (th, tw) = (oh.div_ceil(4), ow.div_ceil(4));
    let len = 36 * c_out * c_in;
    let m = sum_over_bands(
        batch,
        th,
        GRAD_BAND_TILES / tw,
        len,
        |acc, accumulate, b, r0, r1| {
            let [mut v, mut p, mut work] = std::array::from_fn(|_| scratch::scratch());
            let tiles = (r1 - r0) * tw;
            let image = PaddedImage::of(x, shape, b);
            let g = &grad[b * c_out * oh * ow..(b + 1) * c_out * oh * ow];
            let v = v.get(36 * c_in * tiles);
            let p = p.get(36 * c_out * tiles);
            let work = work.get(56 * (tw + 1));
            transform_input(
                image,
                0..c_in,
                tw,
                r0,
                r1,
                &mut point_parts(v, 36, c_in * tiles),
                work,
            );
            transform_grad(g, c_out, oh, ow, tw, r0, r1, p, work);
            weight_gemms(36, [c_out, c_in, tiles], p, v, acc, accumulate);
        },
    );
    // dW = G^T M G per channel pair.
    let mut out = vec![0.0f32; c_out * c_in * 9];
    out.par_chunks_mut(c_in * 9)
        .enumerate()
        .for_each(|(co, dst)| back_transform_rows(&m, co, c_out, c_in, dst));
    out
}

widest! {
    /// `dW = G^T M G` of output channel `co` from `m [36, C_out, C_in]` into `dst [C_in, 3, 3]`,
    /// in f64, along the input channels so that it vectorises.
    fn back_transform_rows(m: &[f32], co: usize, c_out: usize, c_in: usize, dst: &mut [f32]) {
        for c0 in (0..c_in).step_by(LANES) {
            let n = LANES.min(c_in - c0);
            let mut rows = [[0.0f64; LANES]; 36];
            for (p, row) in rows.iter_mut().enumerate() {
                let src = &m[(p * c_out + co) * c_in + c0..(p * c_out + co) * c_in + c0 + n];
                for (r, v) in row.iter_mut().zip(src) {
                    *r = *v as f64;
                }
            }
            // T = G^T M: [3, 6] per channel.
            let mut t = [[[0.0f64; LANES]; 6]; 3];
            for (k, tk) in t.iter_mut().enumerate() {
                for (j, tkj) in tk.iter_mut().enumerate() {
                    for l in 0..LANES {
                        tkj[l] = G[0][k] * rows[j][l]
                            + G[1][k] * rows[6 + j][l]
                            + G[2][k] * rows[12 + j][l]
                            + G[3][k] * rows[18 + j][l]
                            + G[4][k] * rows[24 + j][l]
                            + G[5][k] * rows[30 + j][l];
                    }
                }
            }
            for l in 0..n {
                let dw = &mut dst[(c0 + l) * 9..(c0 + l + 1) * 9];
                for k in 0..3 {
                    for q in 0..3 {
                        let tk = &t[k];
                        dw[k * 3 + q] = (tk[0][l] * G[0][q]
                            + tk[1][l] * G[1][q]
                            + tk[2][l] * G[2][q]
                            + tk[3][l] * G[3][q]
                            + tk[4][l] * G[4][q]
                            + tk[5][l] * G[5][q]) as f32;
                    }
                }
            }
        }
    }
}

/// Tiles per band of the weight gradient (the gemms' inner dimension). Measured here (the
/// weight gradient alone, 64 against 256 in alternation in one process, three runs of medians
/// of 11-15): 128 -> 128 at 128x128 14.7-24.7 -> 13.0-15.0 ms, 128 -> 64 at 128x128 8.8-11.0
/// -> 7.3-9.0 ms; 64 -> 64 at 256x256, 256 -> 256 at 64x64 and 32 -> 32 at 256x256 the same
/// within noise (before 2026-12-24: 256; "128 and 512 measured the same").
const GRAD_BAND_TILES: usize = 64;

/// `A y` for one column `y` of four values (`A = (A^T)^T`, `[6, 4]`).
#[inline(always)]
fn a([y0, y1, y2, y3]: [f32; 4]) -> [f32; 6] {
    let (s02, s13) = (y0 + y2, y1 + y3);
    let (q02, q13) = (y0 + 4.0 * y2, 2.0 * y1 + 8.0 * y3);
    [y0, s02 + s13, s02 - s13, q02 + q13, q02 - q13, y3]
}

/// The `len` values at `off` of each of the first `N` consecutive `stride`-long parts of
/// `buf`, as slices of exactly `len` (so that loops over them need no bounds checks and
/// vectorise). Panics when `buf` ends before the last of them. A plain loop, which inlines
/// (`array::from_fn` here stayed a call per use, ~3% of a training step).
#[inline(always)]
fn parts_mut<const N: usize>(
    buf: &mut [f32],
    stride: usize,
    off: usize,
    len: usize,
) -> [&mut [f32]; N] {
    let mut parts: [&mut [f32]; N] = std::array::from_fn(|_| <&mut [f32]>::default());
    let mut rest = buf;
    for part in &mut parts {
        let cut = stride.min(rest.len());
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(cut);
        *part = &mut head[off..off + len];
        rest = tail;
    }
    parts
}

/// Reslices each named slice to exactly `len` values, so that indexing below `len` needs no
/// bounds check (and the loop vectorises).
macro_rules! exact {
    ($len:expr; $($s:ident),+ $(,)?) => { $(let $s = &$s[..$len];)+ };
    (mut $len:expr; $($s:ident),+ $(,)?) => { $(let $s = &mut $s[..$len];)+ };
}

widest! {
    /// `V = B^T d B` for the tiles of tile rows `r0..r1` of `channels` of one image
    /// `[C_in, H, W]`, read padded (the patch of tile `(ty, tx)` is padded rows
    /// `4 ty .. 4 ty + 5`, columns `4 tx .. 4 tx + 5`), into the 36 points' parts
    /// `v[xi] [channels.len(), (r1 - r0) tw]`; `work` is scratch of `56 (tw + 1)` values.
    ///
    /// The six input rows of a tile row are first split into their four column phases
    /// (columns `4 k + r`), so that `B^T` over the rows and `B` over the columns are loops along
    /// a row with unit stride. Tile rows overlap by two input rows, so the split rows are kept in
    /// eight slots (padded row `y` in slot `y mod 8`) and each tile row after the first splits
    /// only its four new rows.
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
        let n = tw + 1;
        let (phases, combos) = work[..56 * n].split_at_mut(32 * n);
        let slot = |y: usize| y % 8;
        let c0 = channels.start;
        for c in channels {
            for ty in r0..r1 {
                // phases[(slot(y) * 4 + r) n + j] = padded row y, column 4 j + r (columns
                // 4 tw + 2 and 4 tw + 3 lie past the patches: zero, as any column past the
                // image's right padding); rows 4 ty and 4 ty + 1 are the previous tile row's
                // last two.
                let first = if ty == r0 { 0 } else { 2 };
                for k in first..6 {
                    let s = slot(4 * ty + k);
                    let split = &mut phases[s * 4 * n..(s + 1) * 4 * n];
                    let Some(row) = image.row(c, 4 * ty + k) else {
                        split.fill(0.0);
                        continue;
                    };
                    // Quads wholly inside the image row are split straight from it, the
                    // others (in the padding or across its edge) column by column.
                    let (inside, body) = row.inside(4, n);
                    split_phases(body, parts_mut(split, n, inside.start, inside.len()));
                    let [f0, f1, f2, f3] = parts_mut(split, n, 0, n);
                    for j in (0..inside.start).chain(inside.end..n) {
                        f0[j] = row.at(4 * j);
                        f1[j] = row.at(4 * j + 1);
                        f2[j] = row.at(4 * j + 2);
                        f3[j] = row.at(4 * j + 3);
                    }
                }
                // B^T over the rows: combos[(i * 4 + r) n + j].
                for r in 0..4 {
                    let p = |k: usize| {
                        let s = slot(4 * ty + k);
                        &phases[(s * 4 + r) * n..(s * 4 + r + 1) * n]
                    };
                    let (p0, p1, p2, p3, p4, p5) = (p(0), p(1), p(2), p(3), p(4), p(5));
                    let [o0, o1, o2, o3, o4, o5] = parts_mut(combos, 4 * n, r * n, n);
                    by_lanes([p0, p1, p2, p3, p4, p5], [o0, o1, o2, o3, o4, o5], n, bt);
                }
                // B over the columns: columns 4 tx .. 4 tx + 5 are phases 0..3 at tx and
                // phases 0, 1 at tx + 1.
                let off = (c - c0) * tiles + (ty - r0) * tw;
                for i in 0..6 {
                    let q = &combos[i * 4 * n..(i + 1) * 4 * n];
                    let (q0, q1, q2, q3) = (&q[..n], &q[n..2 * n], &q[2 * n..3 * n], &q[3 * n..]);
                    let [d0, d1, d2, d3, d4, d5] = point_rows(&mut v[i * 6..], off, tw);
                    let (q4, q5) = (&q0[1..], &q1[1..]);
                    by_lanes([q0, q1, q2, q3, q4, q5], [d0, d1, d2, d3, d4, d5], tw, bt);
                }
            }
        }
    }
}

widest! {
    /// `Y = A^T M A` for output channel `co` of a band: `m [36, C_out, band_rows tw]` into
    /// `dst`, the band's `rows` output rows of that channel (of `ow` each), plus `add`; `work`
    /// is scratch of at least `24 tw` values.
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
        let full = ow / 4;
        for r in 0..band_rows {
            let base = r * tw;
            let g = |xi: usize| {
                let start = (xi * c_out + co) * tiles + base;
                &m[start..start + tw]
            };
            // A^T over the rows: s[(l * 6 + j) tw + tx] for output row l of the tile.
            let s = &mut work[..24 * tw];
            for j in 0..6 {
                let (m0, m1, m2, m3, m4, m5) = (g(j), g(6 + j), g(12 + j), g(18 + j), g(24 + j), g(30 + j));
                let [s0, s1, s2, s3] = parts_mut(s, 6 * tw, j * tw, tw);
                by_lanes([m0, m1, m2, m3, m4, m5], [s0, s1, s2, s3], tw, at);
            }
            // A over the columns, written out interleaved (columns 4 tx .. 4 tx + 3).
            for l in 0..4 {
                let y = 4 * r + l;
                if y >= rows {
                    break;
                }
                let t = &s[l * 6 * tw..(l + 1) * 6 * tw];
                let col = |j: usize| &t[j * tw..(j + 1) * tw];
                let (t0, t1, t2, t3, t4, t5) = (col(0), col(1), col(2), col(3), col(4), col(5));
                let out = &mut dst[y * ow..(y + 1) * ow];
                let (quads, rest) = out.as_chunks_mut::<4>();
                // The tile partly past the right edge (when ow is no multiple of 4) comes after.
                {
                    exact!(full; t0, t1, t2, t3, t4, t5);
                    exact!(mut full; quads);
                    for tx in 0..full {
                        let y4 = at([t0[tx], t1[tx], t2[tx], t3[tx], t4[tx], t5[tx]]);
                        quads[tx] = y4.map(|v| MaybeUninit::new(v + add));
                    }
                }
                if !rest.is_empty() {
                    let tx = full;
                    let y4 = at([t0[tx], t1[tx], t2[tx], t3[tx], t4[tx], t5[tx]]);
                    for (k, o) in rest.iter_mut().enumerate() {
                        *o = MaybeUninit::new(y4[k] + add);
                    }
                }
            }
        }
    }
}

widest! {
    /// `P = A dY A^T` for the 4x4 tiles of tile rows `r0..r1` of one image's output gradient
    /// `[C_out, OH, OW]` (zeros past its edges), into `p [36, C_out, (r1 - r0) tw]`; `work` is
    /// scratch of at least `40 tw` values.
    fn transform_grad(
        grad: &[f32],
        c_out: usize,
        oh: usize,
        ow: usize,
        tw: usize,
        r0: usize,
        r1: usize,
        p: &mut [f32],
        work: &mut [f32],
    ) {
        let tiles = (r1 - r0) * tw;
        let chunk = c_out * tiles;
        let full = ow / 4;
        let (phases, combos) = work[..40 * tw].split_at_mut(16 * tw);
        for co in 0..c_out {
            let plane = &grad[co * oh * ow..(co + 1) * oh * ow];
            for ty in r0..r1 {
                // phases[(k * 4 + r) tw + tx] = row 4 ty + k, column 4 tx + r (zero past the
                // edges).
                for k in 0..4 {
                    let y = 4 * ty + k;
                    let split = &mut phases[k * 4 * tw..(k + 1) * 4 * tw];
                    if y >= oh {
                        split.fill(0.0);
                        continue;
                    }
                    let row = &plane[y * ow..(y + 1) * ow];
                    split_phases(&row[..4 * full], parts_mut(split, tw, 0, full));
                    let [f0, f1, f2, f3] = parts_mut(split, tw, 0, tw);
                    if full < tw {
                        let tail = &row[4 * full..];
                        for (r, f) in [f0, f1, f2, f3].into_iter().enumerate() {
                            f[full] = tail.get(r).copied().unwrap_or(0.0);
                        }
                    }
                }
                // A over the rows: combos[(i * 4 + r) tw + tx].
                for r in 0..4 {
                    let q = |k: usize| &phases[(k * 4 + r) * tw..(k * 4 + r + 1) * tw];
                    let (q0, q1, q2, q3) = (q(0), q(1), q(2), q(3));
                    let [o0, o1, o2, o3, o4, o5] = parts_mut(combos, 4 * tw, r * tw, tw);
                    by_lanes([q0, q1, q2, q3], [o0, o1, o2, o3, o4, o5], tw, a);
                }
                // A over the columns.
                let off = co * tiles + (ty - r0) * tw;
                for i in 0..6 {
                    let c = &combos[i * 4 * tw..(i + 1) * 4 * tw];
                    let (c0, c1, c2, c3) = (&c[..tw], &c[tw..2 * tw], &c[2 * tw..3 * tw], &c[3 * tw..]);
                    let group = &mut p[i * 6 * chunk..(i + 1) * 6 * chunk];
                    let [d0, d1, d2, d3, d4, d5] = parts_mut(group, chunk, off, tw);
                    by_lanes([c0, c1, c2, c3], [d0, d1, d2, d3, d4, d5], tw, a);
                }
            }
        }
    }
}
