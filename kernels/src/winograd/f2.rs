//! Winograd's F(2x2, 3x3) for the 3x3 stride-1 convolutions that make up most of the networks:
//! each 2x2 block of outputs from its 4x4 input patch with 16 multiplications per (input,
//! output) channel pair instead of 36 (Lavin & Gray, CVPR 2016). Per band of tile rows: the
//! input transform `V = B^T d B` (vectorised along the row), 16 gemms `M_xi = U_xi V_xi` over the
//! channels with the transformed kernels `U = G g G^T`, and the output transform `Y = A^T M A`.
//! The numbers equal the direct convolution up to float rounding (the transforms only add and
//! halve). The weight gradient ([`weight_grad`]) runs the same tiling transposed.
//!
//! F(4x4, 3x3) ([`super::f4`]) takes these convolutions on images of at least 128 of
//! its 4x4 tiles (it needs 36 multiplications per channel pair for 16 outputs where this needs
//! 64, but its kernel and tile transforms cost more, which small images do not repay; in
//! inference, whose transformed kernels are kept, from 16 tiles); this one stays for smaller
//! images and as the comparison (`SLR_CPU_KERNELS=winograd2`). A small image (fewer than
//! [`SMALL_TILES`] tiles) is one band whose gemms run side by side, instead of four narrow bands
//! that would each pack all of the transformed kernels.
//! On the machine of earlier sessions F(4x4, 3x3) measured no faster; on an AMD Zen 1 (256-bit
//! AVX2 at half rate), where the gemms dominate, it is 1.3-1.45x faster at 64-128 channels.

use std::mem::MaybeUninit;
use std::ops::Range;

use rayon::prelude::*;

use super::{Tiling, by_lanes, point_parts, point_rows, weight_gemms};
use crate::bands::sum_over_bands;
use crate::padding::PaddedImage;
use crate::scratch;
use crate::shape::ConvShape;

/// Fewest input channels for which [`conv2d`] takes a convolution (measured here: at 64
/// channels Winograd is 2.3x faster than im2col, 64->64 at 256x256 41 -> 18 ms; at 32 the
/// encoders are no faster).
pub const MIN_CHANNELS: usize = 64;

/// Fewest 2x2 output tiles (over the batch) for which the dispatch takes a convolution: the
/// kernel transform (per call) and 16 narrow gemms cost more than im2col saves on small images
/// of many channels. Measured here (the motion translator's 512 -> 256 layers, medians of 11):
/// at 4x4 0.75 ms with im2col against 3.6-6.2 with F(2x2, 3x3), 8x8 1.7 against 4.1-7.7, 16x16
/// (64 tiles) 4.5 against 6.9-8.1, 32x32 (256 tiles) 9.2 against 7.6-9.5.
pub const MIN_TILES: usize = 256;

/// Whether the dispatch ([`crate::dispatch`], the gradients) takes this convolution: one it
/// [`fits`] with at least [`MIN_TILES`] output tiles over the batch.
pub fn applies(shape: &ConvShape) -> bool {
    let [batch, ..] = shape.input;
    fits(shape)
        && shape
            .output()
            .is_some_and(|[_, _, oh, ow]| batch * oh.div_ceil(2) * ow.div_ceil(2) >= MIN_TILES)
}

/// Whether [`conv2d`] and [`weight_grad`] compute this convolution: 3x3, stride 1, no
/// dilation, enough input channels for the transforms to pay.
pub fn fits(shape: &ConvShape) -> bool {
    let [_, c_in, h, w] = shape.input;
    shape.kernel == [3, 3]
        && shape.stride == [1, 1]
        && shape.dilation == [1, 1]
        && c_in >= MIN_CHANNELS
        && h + 2 * shape.padding[0] >= 4
        && w + 2 * shape.padding[1] >= 4
}

/// `U = G g G^T` for every (output, input) channel pair, as 16 matrices `[C_out, C_in]`: per
/// output channel `[16, C_in]` (one task each), then copied row by row into place.
///
/// A weight used for many inputs is transformed once and given to [`forward`].
pub fn transform_kernels(weight: &[f32], c_out: usize, c_in: usize) -> Vec<f32> {
    super::transform_kernels(weight, [c_out, c_in], [9, 16], kernel_rows)
}

/// Input channels per step of [`kernel_rows`] (its working arrays, on the stack).
const LANES: usize = 64;

widest! {
    /// `U = G g G^T` of one output channel's kernels `g [C_in, 3, 3]` into `dst [16, C_in]`,
    /// along the input channels so that it vectorises; `G = [[1, 0, 0], [1/2, 1/2, 1/2],
    /// [1/2, -1/2, 1/2], [0, 0, 1]]`.
    fn kernel_rows(g: &[f32], c_in: usize, dst: &mut [f32]) {
        for c0 in (0..c_in).step_by(LANES) {
            let n = LANES.min(c_in - c0);
            let mut taps = [[0.0f32; LANES]; 9];
            for (q, plane) in taps.iter_mut().enumerate() {
                for (l, v) in plane[..n].iter_mut().enumerate() {
                    *v = g[(c0 + l) * 9 + q];
                }
            }
            // T = G g: [4, 3] per channel.
            let mut t = [[[0.0f32; LANES]; 3]; 4];
            for c in 0..3 {
                let (g0, g1, g2) = (&taps[c], &taps[3 + c], &taps[6 + c]);
                for l in 0..LANES {
                    t[0][c][l] = g0[l];
                    t[1][c][l] = 0.5 * (g0[l] + g1[l] + g2[l]);
                    t[2][c][l] = 0.5 * (g0[l] - g1[l] + g2[l]);
                    t[3][c][l] = g2[l];
                }
            }
            for (i, [a, b, c]) in t.iter().enumerate() {
                let row = |j: usize| (i * 4 + j) * c_in + c0;
                for l in 0..n {
                    dst[row(0) + l] = a[l];
                    dst[row(1) + l] = 0.5 * (a[l] + b[l] + c[l]);
                    dst[row(2) + l] = 0.5 * (a[l] - b[l] + c[l]);
                    dst[row(3) + l] = c[l];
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
    // 2x2 outputs from 4x4 patches of the padded image; about 512 tiles per band of a larger
    // image (gemms wide enough for the widest microkernel).
    let tiling = Tiling {
        tile: [2, 2],
        points: 16,
        band_tiles: 512,
        small_tiles: SMALL_TILES,
        work: |tw| 16 * (tw + 1),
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

/// Fewer tiles than this per image (smaller than 64x64) make [`conv2d`] take the image as one
/// band with its 16 gemms in parallel (four bands of a few tiles each would pack all of `U` for
/// gemms a few tiles wide). Measured here: 128->128 at 24x24 2.7 -> 1.9 ms, 64->64 at 16x16
/// 0.56 -> 0.36 ms, 256->256 at 32x32 13.0 -> 11.6 ms.
const SMALL_TILES: usize = 1024;

/// `d loss / d weight` of a convolution that [`applies`], from `d loss / d out`: the same
/// tiling transposed, `dW = G^T (sum over tiles of (A dY A^T) . (B^T d B)) G`, i.e. per band of
/// tile rows the input transform of the forward, the output gradient's transform
/// `P = A dY A^T`, and 16 gemms `M_xi += P_xi V_xi^T` whose inner dimension is the band's
/// tiles (16 multiplications per tile and channel pair instead of 36). The bands are dealt to a
/// fixed number of workers round-robin and the workers' sums added in worker order, so the
/// result does not depend on scheduling.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `grad [B, C_out, OH, OW]` -> `[C_out, C_in, 3, 3]`, row-major.
pub fn weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let (th, tw) = (oh.div_ceil(2), ow.div_ceil(2));
    // Bands of about 128 tiles (their two transforms stay in a core's L2 with the gemm's
    // panels; measured here 1.2x faster than 512).
    let len = 16 * c_out * c_in;
    let m = sum_over_bands(batch, th, 128 / tw, len, |acc, accumulate, b, r0, r1| {
        let [mut v, mut p, mut work] = std::array::from_fn(|_| scratch::scratch());
        let tiles = (r1 - r0) * tw;
        let image = PaddedImage::of(x, shape, b);
        let g = &grad[b * c_out * oh * ow..(b + 1) * c_out * oh * ow];
        let v = v.get(16 * c_in * tiles);
        let p = p.get(16 * c_out * tiles);
        let work = work.get(16 * (tw + 1));
        transform_input(
            image,
            0..c_in,
            tw,
            r0,
            r1,
            &mut point_parts(v, 16, c_in * tiles),
            work,
        );
        transform_grad(g, c_out, oh, ow, tw, r0, r1, p, work);
        weight_gemms(16, [c_out, c_in, tiles], p, v, acc, accumulate);
    });
    // dW = G^T M G per channel pair, with G^T = [[1, 1/2, 1/2, 0], [0, 1/2, -1/2, 0],
    // [0, 1/2, 1/2, 1]].
    let mut out = vec![0.0f32; c_out * c_in * 9];
    out.par_chunks_mut(c_in * 9)
        .enumerate()
        .for_each(|(co, dst)| {
            for (ci, dw) in dst.chunks_exact_mut(9).enumerate() {
                let at = |i: usize, j: usize| m[((i * 4 + j) * c_out + co) * c_in + ci];
                // T = G^T M: [3, 4], built column by column.
                let columns: [[f32; 3]; 4] = std::array::from_fn(|j| {
                    let (m0, m1, m2, m3) = (at(0, j), at(1, j), at(2, j), at(3, j));
                    [m0 + 0.5 * (m1 + m2), 0.5 * (m1 - m2), 0.5 * (m1 + m2) + m3]
                });
                for i in 0..3 {
                    let [t0, t1, t2, t3] = columns.map(|c| c[i]);
                    dw[i * 3] = t0 + 0.5 * (t1 + t2);
                    dw[i * 3 + 1] = 0.5 * (t1 - t2);
                    dw[i * 3 + 2] = 0.5 * (t1 + t2) + t3;
                }
            }
        });
    out
}

widest! {
    /// `V = B^T d B` for the tiles of tile rows `r0..r1` of one image `[C_in, H, W]`, read
    /// padded (the patch of tile `(ty, tx)` is padded rows `2 ty .. 2 ty + 3`, columns
    /// `2 tx .. 2 tx + 3`), of `channels`, into the 16 points' parts
    /// `v[xi] [channels.len(), (r1 - r0) tw]`; `rows` is scratch of `16 (tw + 1)` values.
    ///
    /// Every loop runs along a row with unit stride (the patch rows are copied out padded, the
    /// even and odd columns split apart), so that the compiler vectorises all of it.
    fn transform_input(
        image: PaddedImage<'_>,
        channels: Range<usize>,
        tw: usize,
        r0: usize,
        r1: usize,
        v: &mut [&mut [f32]],
        rows: &mut [f32],
    ) {
        let tiles = (r1 - r0) * tw;
        let half = tw + 1;
        let (rows, patch_rows) = rows[..16 * half].split_at_mut(8 * half);
        let c_first = channels.start;
        for c in channels {
            for ty in r0..r1 {
                // The tile row's four padded input rows, `2 tw + 2` values each.
                for (k, dst) in patch_rows.chunks_exact_mut(2 * half).enumerate() {
                    image.copy_row(c, 2 * ty + k, dst);
                }
                let row = |k: usize| &patch_rows[k * 2 * half..(k + 1) * 2 * half];
                let (d0, d1, d2, d3) = (row(0), row(1), row(2), row(3));
                // B^T along the columns of the patch: four combinations of the four input rows,
                // each as its even and its odd columns.
                let mut parts = rows[..8 * half].chunks_exact_mut(half);
                let mut next = || parts.next().expect("eight parts");
                let (e0, o0, e1, o1) = (next(), next(), next(), next());
                let (e2, o2, e3, o3) = (next(), next(), next(), next());
                for (k, (((a, b), c2), d)) in d0
                    .chunks_exact(2)
                    .zip(d1.chunks_exact(2))
                    .zip(d2.chunks_exact(2))
                    .zip(d3.chunks_exact(2))
                    .enumerate()
                {
                    e0[k] = a[0] - c2[0];
                    o0[k] = a[1] - c2[1];
                    e1[k] = b[0] + c2[0];
                    o1[k] = b[1] + c2[1];
                    e2[k] = c2[0] - b[0];
                    o2[k] = c2[1] - b[1];
                    e3[k] = b[0] - d[0];
                    o3[k] = b[1] - d[1];
                }
                // B along each combination's row: columns (2tx, 2tx+1, 2tx+2, 2tx+3) are
                // (even[tx], odd[tx], even[tx+1], odd[tx+1]).
                let off = (c - c_first) * tiles + (ty - r0) * tw;
                for (i, (e, o)) in [(&*e0, &*o0), (&*e1, &*o1), (&*e2, &*o2), (&*e3, &*o3)]
                    .into_iter()
                    .enumerate()
                {
                    let [v0, v1, v2, v3] = point_rows(&mut v[i * 4..], off, tw);
                    let (ea, eb) = (&e[..tw], &e[1..=tw]);
                    let (oa, ob) = (&o[..tw], &o[1..=tw]);
                    by_lanes([ea, eb, oa, ob], [v0, v1, v2, v3], tw, |[ea, eb, oa, ob]| {
                        [ea - eb, oa + eb, eb - oa, oa - ob]
                    });
                }
            }
        }
    }
}

widest! {
    /// `Y = A^T M A` for output channel `co` of a band: `m [16, C_out, band_rows tw]` into `dst`,
    /// the band's output rows of that channel (`min(2 band_rows, rows_left)` rows of `ow`), plus
    /// `add`; `pair` is scratch of `8 tw` values.
    fn transform_output(
        m: &[f32],
        co: usize,
        c_out: usize,
        tiles: usize,
        tw: usize,
        band_rows: usize,
        ow: usize,
        rows_left: usize,
        add: f32,
        dst: &mut [MaybeUninit<f32>],
        pair: &mut [f32],
    ) {
        let rows = rows_left.min(2 * band_rows);
        for r in 0..band_rows {
            let base = r * tw;
            let g = |xi: usize| {
                let start = (xi * c_out + co) * tiles + base;
                &m[start..start + tw]
            };
            // A^T over the rows: s_j = m_0j + m_1j + m_2j, d_j = m_1j - m_2j - m_3j.
            let mut parts = pair[..8 * tw].chunks_exact_mut(tw);
            let mut sd: [&mut [f32]; 8] = std::array::from_fn(|_| parts.next().expect("eight"));
            for j in 0..4 {
                let (m0, m1, m2, m3) = (g(j), g(4 + j), g(8 + j), g(12 + j));
                let (s, d) = sd.split_at_mut(4);
                let (s, d) = (&mut *s[j], &mut *d[j]);
                by_lanes([m0, m1, m2, m3], [s, d], tw, |[m0, m1, m2, m3]| {
                    [m0 + m1 + m2, m1 - m2 - m3]
                });
            }
            // A over the columns, written out interleaved (column 2tx, then 2tx + 1).
            for (dy, t) in [&sd[..4], &sd[4..]].into_iter().enumerate() {
                let y = 2 * r + dy;
                if y >= rows {
                    break;
                }
                let (t0, t1, t2, t3) = (&t[0][..tw], &t[1][..tw], &t[2][..tw], &t[3][..tw]);
                let out = &mut dst[y * ow..(y + 1) * ow];
                let (pairs, last) = out.split_at_mut(ow / 2 * 2);
                for (tx, p) in pairs.chunks_exact_mut(2).enumerate() {
                    p[0] = MaybeUninit::new(t0[tx] + t1[tx] + t2[tx] + add);
                    p[1] = MaybeUninit::new(t1[tx] - t2[tx] - t3[tx] + add);
                }
                if let Some(x) = last.first_mut() {
                    let tx = ow / 2;
                    *x = MaybeUninit::new(t0[tx] + t1[tx] + t2[tx] + add);
                }
            }
        }
    }
}

widest! {
    /// `P = A dY A^T` (`A = [[1, 0], [1, 1], [1, -1], [0, -1]]`) for the 2x2 tiles of tile rows
    /// `r0..r1` of one image's output gradient `[C_out, OH, OW]` (zeros past its edges), into
    /// `p [16, C_out, (r1 - r0) tw]`; `work` is scratch of `4 (tw + 1)` values.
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
        let (even, odd) = work[..4 * tw].split_at_mut(2 * tw);
        for co in 0..c_out {
            let plane = &grad[co * oh * ow..(co + 1) * oh * ow];
            for ty in r0..r1 {
                // The tile row's two gradient rows as even and odd columns, zero past the edges.
                for (k, (e, o)) in even.chunks_exact_mut(tw).zip(odd.chunks_exact_mut(tw)).enumerate()
                {
                    let y = 2 * ty + k;
                    e.fill(0.0);
                    o.fill(0.0);
                    if y < oh {
                        let row = &plane[y * ow..(y + 1) * ow];
                        for (tx, pair) in row.chunks(2).enumerate() {
                            e[tx] = pair[0];
                            if let Some(&b) = pair.get(1) {
                                o[tx] = b;
                            }
                        }
                    }
                }
                let (e0, e1) = even.split_at(tw);
                let (o0, o1) = odd.split_at(tw);
                let off = co * tiles + (ty - r0) * tw;
                // A over the rows: (g0, g0 + g1, g0 - g1, -g1), then over the columns the same.
                for i in 0..4 {
                    let group = &mut p[i * 4 * chunk..(i + 1) * 4 * chunk];
                    let (p0, rest) = group.split_at_mut(chunk);
                    let (p1, rest) = rest.split_at_mut(chunk);
                    let (p2, p3) = rest.split_at_mut(chunk);
                    let (p0, p1) = (&mut p0[off..off + tw], &mut p1[off..off + tw]);
                    let (p2, p3) = (&mut p2[off..off + tw], &mut p3[off..off + tw]);
                    for tx in 0..tw {
                        let (x, y) = match i {
                            0 => (e0[tx], o0[tx]),
                            1 => (e0[tx] + e1[tx], o0[tx] + o1[tx]),
                            2 => (e0[tx] - e1[tx], o0[tx] - o1[tx]),
                            _ => (-e1[tx], -o1[tx]),
                        };
                        p0[tx] = x;
                        p1[tx] = x + y;
                        p2[tx] = x - y;
                        p3[tx] = -y;
                    }
                }
            }
        }
    }
}
