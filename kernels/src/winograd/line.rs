//! Winograd's F(2, 5) along one axis, for the 1x5 and 5x1 stride-1 convolutions (RAFT's
//! separable ConvGRU, whose six such layers are about a third of its work): each pair of
//! outputs along the kernel's axis from its six inputs with 6 multiplications per (input,
//! output) channel pair instead of 10.
//!
//! It is F(2x2, 5x5) ([`super::f2k5`]) along one axis only: the same points (0, 1, -1, 2, -2
//! and infinity), so F(4x4, 3x3)'s `B^T` ([`super::f4`]), F(2x2, 5x5)'s `G` `[6, 5]` and
//! `A^T` `[2, 6]`. A 1x5 kernel's tiles are 1x2 outputs from a 1x6 patch, a 5x1 kernel's 2x1
//! from a 6x1 patch; both run on the shared driver ([`super::forward`]): per band of tile rows
//! `V = B^T d`, 6 gemms `M_xi = U_xi V_xi` over the channels with `U = G g` (in f64), and
//! `Y = A^T M`. Forward only: the weight gradient of such a layer stays on the shifted-band
//! gemms ([`crate::dispatch`]); its input gradient, a forward 1x5 or 5x1 convolution, comes
//! here.
//!
//! Its transforms multiply by up to 5 and 16/24: relative to the largest output it rounds
//! ~1e-7..1e-6 (tested against the definition).

use std::mem::MaybeUninit;

use super::Tiling;
use super::f2k5::{G, at};
use super::f4::bt;
use crate::padding::PaddedImage;
use crate::shape::ConvShape;

/// Fewest input channels for which the dispatch takes a convolution.
pub const MIN_CHANNELS: usize = 32;

/// Fewest output tiles (pairs of outputs, over the batch) for which the dispatch takes a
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
        && shape
            .output()
            .is_some_and(|[_, _, oh, ow]| batch * oh * ow.div_ceil(2) >= MIN_TILES)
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

/// `U = G g` for every (output, input) channel pair, as 6 matrices `[C_out, C_in]` (computed
/// in f64): per output channel `[6, C_in]` (one task each), then copied row by row into
/// place. Both axes' kernels hold their five taps contiguously, so one transform serves both.
///
/// A weight used for many inputs is transformed once and given to [`forward`].
pub fn transform_kernels(weight: &[f32], c_out: usize, c_in: usize) -> Vec<f32> {
    super::transform_kernels(weight, [c_out, c_in], [5, 6], kernel_rows)
}

/// `U = G g` of one output channel's kernels `g [C_in, 5]` into `dst [6, C_in]`, in f64.
fn kernel_rows(g: &[f32], c_in: usize, dst: &mut [f32]) {
    for (c, taps) in g.chunks_exact(5).enumerate() {
        for (i, gi) in G.iter().enumerate() {
            let u: f64 = gi.iter().zip(taps).map(|(&gk, &t)| gk * t as f64).sum();
            dst[i * c_in + c] = u as f32;
        }
    }
}

/// Tiles per band of tile rows on a larger image (the gemms' width).
const BAND_TILES: usize = 128;

/// Fewer tiles than this per image make [`conv2d`] take the image as one band with its 6 gemms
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
            Axis::Row => [1, 2],
            Axis::Column => [2, 1],
        },
        points: 6,
        band_tiles: BAND_TILES,
        small_tiles: SMALL_TILES,
        work: match axis {
            Axis::Row => |tw| 4 * (tw + 2),
            Axis::Column => |tw| 6 * tw,
        },
    };
    match axis {
        Axis::Row => super::forward(x, u, bias, shape, &tiling, row_input, row_output),
        Axis::Column => super::forward(x, u, bias, shape, &tiling, column_input, column_output),
    }
}

widest! {
    /// `V = B^T d` for the 1x2 tiles of rows `r0..r1` of one image `[C_in, H, W]`, read padded
    /// (the patch of tile `(ty, tx)` is padded row `ty`, columns `2 tx .. 2 tx + 5`), into
    /// `v [6, C_in, (r1 - r0) tw]`; `work` is scratch of `4 (tw + 2)` values.
    ///
    /// Each row is copied out padded and split into its even and odd columns, so that `B^T`
    /// is a loop along the row with unit stride.
    fn row_input(
        image: PaddedImage<'_>,
        c_in: usize,
        tw: usize,
        r0: usize,
        r1: usize,
        v: &mut [f32],
        work: &mut [f32],
    ) {
        let tiles = (r1 - r0) * tw;
        let chunk = c_in * tiles;
        let n = tw + 2;
        let (row, phases) = work[..4 * n].split_at_mut(2 * n);
        let (even, odd) = phases.split_at_mut(n);
        for c in 0..c_in {
            for ty in r0..r1 {
                image.copy_row(c, ty, row);
                for ((e, o), pair) in even.iter_mut().zip(odd.iter_mut()).zip(row.chunks_exact(2)) {
                    (*e, *o) = (pair[0], pair[1]);
                }
                // Columns 2 tx .. 2 tx + 5 are the even and odd columns at tx, tx + 1, tx + 2.
                let (q0, q1, q2, q3, q4, q5) =
                    (&even[..tw], &odd[..tw], &even[1..=tw], &odd[1..=tw], &even[2..], &odd[2..]);
                let off = c * tiles + (ty - r0) * tw;
                let mut outs = v.chunks_exact_mut(chunk).map(|part| &mut part[off..off + tw]);
                let mut next = || outs.next().expect("six points");
                let (d0, d1, d2, d3, d4, d5) = (next(), next(), next(), next(), next(), next());
                for tx in 0..tw {
                    let t = bt([q0[tx], q1[tx], q2[tx], q3[tx], q4[tx], q5[tx]]);
                    (d0[tx], d1[tx], d2[tx], d3[tx], d4[tx], d5[tx]) = (t[0], t[1], t[2], t[3], t[4], t[5]);
                }
            }
        }
    }
}

widest! {
    /// `Y = A^T M` for output channel `co` of a band of 1x2 tiles: `m [6, C_out, band_rows tw]`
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
        let full = ow / 2;
        for y in 0..band_rows.min(rows) {
            let g = |xi: usize| {
                let start = (xi * c_out + co) * tiles + y * tw;
                &m[start..start + tw]
            };
            let (m0, m1, m2, m3, m4, m5) = (g(0), g(1), g(2), g(3), g(4), g(5));
            let out = &mut dst[y * ow..(y + 1) * ow];
            let (pairs, last) = out.split_at_mut(2 * full);
            for (tx, p) in pairs.chunks_exact_mut(2).enumerate() {
                let y2 = at([m0[tx], m1[tx], m2[tx], m3[tx], m4[tx], m5[tx]]);
                p[0] = MaybeUninit::new(y2[0] + add);
                p[1] = MaybeUninit::new(y2[1] + add);
            }
            // The tile partly past the right edge (an odd ow).
            if let Some(x) = last.first_mut() {
                let tx = full;
                let y2 = at([m0[tx], m1[tx], m2[tx], m3[tx], m4[tx], m5[tx]]);
                *x = MaybeUninit::new(y2[0] + add);
            }
        }
    }
}

widest! {
    /// `V = B^T d` for the 2x1 tiles of tile rows `r0..r1` of one image `[C_in, H, W]`, read
    /// padded (the patch of tile `(ty, tx)` is padded rows `2 ty .. 2 ty + 5`, column `tx`),
    /// into `v [6, C_in, (r1 - r0) tw]`; `work` is scratch of `6 tw` values.
    fn column_input(
        image: PaddedImage<'_>,
        c_in: usize,
        tw: usize,
        r0: usize,
        r1: usize,
        v: &mut [f32],
        work: &mut [f32],
    ) {
        let tiles = (r1 - r0) * tw;
        let chunk = c_in * tiles;
        let mut lines = work[..6 * tw].chunks_exact_mut(tw);
        let mut next = || lines.next().expect("six rows");
        let (l0, l1, l2, l3, l4, l5) = (next(), next(), next(), next(), next(), next());
        for c in 0..c_in {
            for ty in r0..r1 {
                for (k, line) in [&mut *l0, &mut *l1, &mut *l2, &mut *l3, &mut *l4, &mut *l5]
                    .into_iter()
                    .enumerate()
                {
                    image.copy_row(c, 2 * ty + k, line);
                }
                let off = c * tiles + (ty - r0) * tw;
                let mut outs = v.chunks_exact_mut(chunk).map(|part| &mut part[off..off + tw]);
                let mut next = || outs.next().expect("six points");
                let (d0, d1, d2, d3, d4, d5) = (next(), next(), next(), next(), next(), next());
                let (q0, q1, q2, q3, q4, q5) = (&*l0, &*l1, &*l2, &*l3, &*l4, &*l5);
                for tx in 0..tw {
                    let t = bt([q0[tx], q1[tx], q2[tx], q3[tx], q4[tx], q5[tx]]);
                    (d0[tx], d1[tx], d2[tx], d3[tx], d4[tx], d5[tx]) = (t[0], t[1], t[2], t[3], t[4], t[5]);
                }
            }
        }
    }
}

widest! {
    /// `Y = A^T M` for output channel `co` of a band of 2x1 tiles: `m [6, C_out, band_rows tw]`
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
            let (m0, m1, m2, m3, m4, m5) = (g(0), g(1), g(2), g(3), g(4), g(5));
            let (top, rest) = dst[2 * r * ow..].split_at_mut(ow);
            // The second row of the band's last tile row lies past the output when `rows` is odd.
            let below = (2 * r + 1 < rows).then(|| &mut rest[..ow]);
            match below {
                Some(bottom) => {
                    for x in 0..ow {
                        let y2 = at([m0[x], m1[x], m2[x], m3[x], m4[x], m5[x]]);
                        top[x] = MaybeUninit::new(y2[0] + add);
                        bottom[x] = MaybeUninit::new(y2[1] + add);
                    }
                }
                None => {
                    for x in 0..ow {
                        let y2 = at([m0[x], m1[x], m2[x], m3[x], m4[x], m5[x]]);
                        top[x] = MaybeUninit::new(y2[0] + add);
                    }
                }
            }
        }
    }
}
