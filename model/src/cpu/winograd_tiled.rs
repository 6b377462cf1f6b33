//! Winograd's F(m x m, 3x3) for the 3x3 stride-1 convolutions, for tiles of `M x M` outputs
//! from `T x T` input patches (`T = M + 2`): the pipeline of F(4x4, 3x3) ([`super::winograd4`]),
//! written for any [`Tiling`] (its transform matrices). Per band of tile rows the input transform `V = B^T d B`, `T^2` gemms
//! `M_xi = U_xi V_xi` over the channels with `U = G g G^T`, and `Y = A^T M A` (Lavin & Gray,
//! CVPR 2016); the weight gradient runs the same tiling transposed.
//!
//! The transforms are loops along a row with unit stride (the rows of a patch split into their
//! `M` column phases first), written once for any `M` and `T` and compiled per tiling, so that
//! each one's loops unroll over its own sizes and vectorise along the row.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use super::conv::ConvShape;
use super::padded::PaddedImage;

/// A Winograd tiling F(M x M, 3x3), `T = M + 2`: its three transform matrices.
pub(super) trait Tiling<const M: usize, const T: usize> {
    /// `G`, `[T, 3]` (the kernel transform, applied in f64).
    const G: [[f64; 3]; T];
    /// Tiles per band of tile rows (the forward gemms' width, the weight gemms' depth).
    const BAND_TILES: usize;
    /// Fewer tiles than this per image make the forward take the image as one band with its
    /// `T^2` gemms in parallel.
    const SMALL_TILES: usize;
    /// `B^T d` for one column `d` of `T` values.
    fn bt(d: [f32; T]) -> [f32; T];
    /// `A^T m` for one column `m` of `T` values.
    fn at(m: [f32; T]) -> [f32; M];
    /// `A y` for one column `y` of `M` values.
    fn a(y: [f32; M]) -> [f32; T];
}

/// Input channels per step of [`kernel_rows`] and [`back_transform_rows`] (their working
/// arrays, on the stack).
const LANES: usize = 32;

/// `U = G g G^T` for every (output, input) channel pair, as `T^2` matrices `[C_out, C_in]`
/// (computed in f64): per output channel `[T^2, C_in]` (one task each, into this thread's
/// scratch: a fresh buffer of this size would cost page faults on every call), then copied row
/// by row into place.
fn transform_kernels<const M: usize, const T: usize, K: Tiling<M, T>>(
    weight: &[f32],
    c_out: usize,
    c_in: usize,
) -> Vec<f32> {
    let mut scratch = super::scratch::scratch();
    let per_out = scratch.get(c_out * T * T * c_in);
    per_out
        .par_chunks_mut(T * T * c_in)
        .enumerate()
        .for_each(|(co, dst)| {
            kernel_rows::<M, T, K>(&weight[co * c_in * 9..(co + 1) * c_in * 9], c_in, dst);
        });
    super::winograd::regroup(per_out, T * T, c_out, c_in)
}

widest! {
    /// `U = G g G^T` of one output channel's kernels `g [C_in, 3, 3]` into `dst [T^2, C_in]`,
    /// along the input channels so that it vectorises.
    fn kernel_rows[const M: usize, const T: usize, K: Tiling<M, T>][M, T, K](
        g: &[f32],
        c_in: usize,
        dst: &mut [f32],
    ) {
        for c0 in (0..c_in).step_by(LANES) {
            let n = LANES.min(c_in - c0);
            let mut taps = [[0.0f64; LANES]; 9];
            for (q, plane) in taps.iter_mut().enumerate() {
                for (l, v) in plane[..n].iter_mut().enumerate() {
                    *v = g[(c0 + l) * 9 + q] as f64;
                }
            }
            // G g: [T, 3] per channel.
            let mut t = [[[0.0f64; LANES]; 3]; T];
            for (i, row) in t.iter_mut().enumerate() {
                let gi = K::G[i];
                for (c, tc) in row.iter_mut().enumerate() {
                    let (g0, g1, g2) = (&taps[c], &taps[3 + c], &taps[6 + c]);
                    for l in 0..LANES {
                        tc[l] = gi[0] * g0[l] + gi[1] * g1[l] + gi[2] * g2[l];
                    }
                }
            }
            for (i, [t0, t1, t2]) in t.iter().enumerate() {
                for j in 0..T {
                    let gj = K::G[j];
                    let at = (i * T + j) * c_in + c0;
                    for (l, o) in dst[at..at + n].iter_mut().enumerate() {
                        *o = (t0[l] * gj[0] + t1[l] * gj[1] + t2[l] * gj[2]) as f32;
                    }
                }
            }
        }
    }
}

/// `out = conv(x, weight) + bias` for a 3x3, stride-1 convolution with an output.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, 3, 3]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major.
pub(super) fn conv2d<const M: usize, const T: usize, K: Tiling<M, T>>(
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    shape: &ConvShape,
) -> Vec<f32> {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let points = T * T;
    // Tiles of M x M outputs, from T x T patches of the padded image (zeros past its end).
    let (th, tw) = (oh.div_ceil(M), ow.div_ceil(M));
    let u = transform_kernels::<M, T, K>(weight, c_out, c_in);
    let small = th * tw < K::SMALL_TILES;
    // A small image is one band, its gemms side by side; a larger one at least four bands so
    // that every core gets work.
    let rows_per_band = if small {
        th
    } else {
        (K::BAND_TILES / tw).clamp(1, th.div_ceil(4))
    };
    let band_out = rows_per_band * M * ow;
    // Each task writes output rows [M r0, M r1) of every channel of one image.
    // Every value is written by the output transform (not zero-filled first).
    let write = |out: &mut [MaybeUninit<f32>]| {
        let tasks = super::winograd::band_tasks(out, [c_out, oh * ow], band_out);
        tasks.into_par_iter().for_each_init(
            || std::array::from_fn::<_, 3, _>(|_| super::scratch::scratch()),
            |[v, m, work], (b, band, mut planes)| {
                let r0 = band * rows_per_band;
                let r1 = (r0 + rows_per_band).min(th);
                let tiles = (r1 - r0) * tw;
                let image = PaddedImage::of(x, shape, b);
                let v = v.get(points * c_in * tiles);
                let m = m.get(points * c_out * tiles);
                let work_len = work_len::<M, T>(tw);
                transform_input::<M, T, K>(image, c_in, tw, r0, r1, v, work.get(work_len));
                let gemm = |xi: usize, m_xi: &mut [f32]| {
                    super::winograd::point_gemm(xi, [c_out, c_in, tiles], &u, v, m_xi)
                };
                let rows = (oh - M * r0).min(M * (r1 - r0));
                let output =
                    |co: usize, dst: &mut [MaybeUninit<f32>], m: &[f32], work: &mut [f32]| {
                        let add = bias.map_or(0.0, |b| b[co]);
                        let band = [tiles, tw, r1 - r0, ow, rows];
                        transform_output::<M, T, K>(m, co, c_out, band, add, dst, work);
                    };
                super::winograd::gemms_then_output(
                    m,
                    c_out * tiles,
                    small,
                    gemm,
                    &mut planes,
                    work,
                    work_len,
                    output,
                );
            },
        );
    };
    // SAFETY: the tasks cover every (image, band) slice of every channel plane, and each
    // output transform writes all of its slice's rows.
    unsafe { super::scratch::written_by(batch * c_out * oh * ow, write) }
}

/// Scratch the transforms of a band `tw` tiles wide need.
fn work_len<const M: usize, const T: usize>(tw: usize) -> usize {
    2 * T * M * (tw + 1)
}

/// `d loss / d weight` of a 3x3, stride-1 convolution with an output, from `d loss / d out`:
/// the tiling transposed, `dW = G^T (sum over tiles of (A dY A^T) . (B^T d B)) G` (as
/// [`super::winograd::weight_grad`] for F(2x2, 3x3)): per band of tile rows the forward's input
/// transform, the output gradient's `P = A dY A^T`, and `T^2` gemms `M_xi += P_xi V_xi^T` over
/// the band's tiles; bands summed by [`super::conv_grad::sum_over_bands`] (fixed workers, fixed
/// order), the back transform in f64.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `grad [B, C_out, OH, OW]` -> `[C_out, C_in, 3, 3]`, row-major.
pub(super) fn weight_grad<const M: usize, const T: usize, K: Tiling<M, T>>(
    x: &[f32],
    grad: &[f32],
    shape: &ConvShape,
) -> Vec<f32> {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let points = T * T;
    let (th, tw) = (oh.div_ceil(M), ow.div_ceil(M));
    let len = points * c_out * c_in;
    let m = super::conv_grad::sum_over_bands(
        batch,
        th,
        K::BAND_TILES / tw,
        len,
        |acc, accumulate, b, r0, r1| {
            let [mut v, mut p, mut work] = std::array::from_fn(|_| super::scratch::scratch());
            let tiles = (r1 - r0) * tw;
            let image = PaddedImage::of(x, shape, b);
            let g = &grad[b * c_out * oh * ow..(b + 1) * c_out * oh * ow];
            let v = v.get(points * c_in * tiles);
            let p = p.get(points * c_out * tiles);
            let work = work.get(work_len::<M, T>(tw));
            transform_input::<M, T, K>(image, c_in, tw, r0, r1, v, work);
            transform_grad::<M, T, K>(g, [c_out, oh, ow], [tw, r0, r1], p, work);
            super::winograd::weight_gemms(points, [c_out, c_in, tiles], p, v, acc, accumulate);
        },
    );
    // dW = G^T M G per channel pair.
    let mut out = vec![0.0f32; c_out * c_in * 9];
    out.par_chunks_mut(c_in * 9)
        .enumerate()
        .for_each(|(co, dst)| back_transform_rows::<M, T, K>(&m, co, c_out, c_in, dst));
    out
}

widest! {
    /// `dW = G^T M G` of output channel `co` from `m [T^2, C_out, C_in]` into `dst [C_in, 3, 3]`,
    /// in f64, along the input channels so that it vectorises.
    fn back_transform_rows[const M: usize, const T: usize, K: Tiling<M, T>][M, T, K](
        m: &[f32],
        co: usize,
        c_out: usize,
        c_in: usize,
        dst: &mut [f32],
    ) {
        for c0 in (0..c_in).step_by(LANES) {
            let n = LANES.min(c_in - c0);
            // rows[i][j]: point (i, j).
            let mut rows = [[[0.0f64; LANES]; T]; T];
            for (i, row) in rows.iter_mut().enumerate() {
                for (j, point) in row.iter_mut().enumerate() {
                    let at = ((i * T + j) * c_out + co) * c_in + c0;
                    for (r, v) in point.iter_mut().zip(&m[at..at + n]) {
                        *r = *v as f64;
                    }
                }
            }
            // G^T M: [3, T] per channel.
            let mut t = [[[0.0f64; LANES]; T]; 3];
            for (k, tk) in t.iter_mut().enumerate() {
                for (j, tkj) in tk.iter_mut().enumerate() {
                    for (i, row) in rows.iter().enumerate() {
                        let g = K::G[i][k];
                        for l in 0..LANES {
                            tkj[l] += g * row[j][l];
                        }
                    }
                }
            }
            for l in 0..n {
                let dw = &mut dst[(c0 + l) * 9..(c0 + l + 1) * 9];
                for (k, tk) in t.iter().enumerate() {
                    for q in 0..3 {
                        let mut sum = 0.0f64;
                        for (j, tkj) in tk.iter().enumerate() {
                            sum += tkj[l] * K::G[j][q];
                        }
                        dw[k * 3 + q] = sum as f32;
                    }
                }
            }
        }
    }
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

/// [`parts_mut`], read only.
#[inline(always)]
fn parts<const N: usize>(buf: &[f32], stride: usize, off: usize, len: usize) -> [&[f32]; N] {
    let mut parts: [&[f32]; N] = [&[]; N];
    for (k, part) in parts.iter_mut().enumerate() {
        *part = &buf[k * stride + off..k * stride + off + len];
    }
    parts
}

/// Value `j` of each of `N` slices.
#[inline(always)]
fn gather<const N: usize>(slices: &[&[f32]; N], j: usize) -> [f32; N] {
    let mut column = [0.0f32; N];
    for (c, s) in column.iter_mut().zip(slices) {
        *c = s[j];
    }
    column
}

/// Writes `values` as value `j` of each of `N` slices.
#[inline(always)]
fn scatter<const N: usize>(slices: &mut [&mut [f32]; N], j: usize, values: [f32; N]) {
    for (s, v) in slices.iter_mut().zip(values) {
        s[j] = v;
    }
}

/// Lanes per step of [`map_columns`] (one AVX2 register of f32).
const STEP: usize = 8;

/// `f` applied to each column `j < len` of the `I` slices `src` (each at least `len` long),
/// its `O` results handed to `store(j0, count, results)` in blocks of [`STEP`] columns
/// `j0..j0 + count` (`results[o][l]` for column `j0 + l`). The last block overlaps the one
/// before when `len` is no multiple of [`STEP`] (its columns computed again, the same values
/// stored again), so that every block is a whole vector whatever the row's width (a vector
/// loop's scalar remainder was most of a row of 11-43 tiles); rows narrower than a block go
/// column by column. The blocks are copied in and out of local arrays, which lets the compiler
/// vectorise `f` across the block without alias checks.
#[inline(always)]
fn map_columns<const I: usize, const O: usize>(
    len: usize,
    src: &[&[f32]; I],
    f: impl Fn([f32; I]) -> [f32; O],
    mut store: impl FnMut(usize, usize, &[[f32; STEP]; O]),
) {
    if len < STEP {
        for j in 0..len {
            let r = f(gather(src, j));
            let mut one = [[0.0f32; STEP]; O];
            for (o, v) in one.iter_mut().zip(r) {
                o[0] = v;
            }
            store(j, 1, &one);
        }
        return;
    }
    let mut next = 0;
    loop {
        let j0 = next.min(len - STEP);
        let mut ins = [[0.0f32; STEP]; I];
        for (v, col) in ins.iter_mut().zip(src) {
            v.copy_from_slice(&col[j0..j0 + STEP]);
        }
        let mut outs = [[0.0f32; STEP]; O];
        for l in 0..STEP {
            let mut column = [0.0f32; I];
            for (c, v) in column.iter_mut().zip(&ins) {
                *c = v[l];
            }
            for (o, r) in outs.iter_mut().zip(f(column)) {
                o[l] = r;
            }
        }
        store(j0, STEP, &outs);
        if j0 == len - STEP {
            break;
        }
        next += STEP;
    }
}

/// [`map_columns`] into the `O` slices `dst` (columns `j < len` of each).
#[inline(always)]
fn map_into<const I: usize, const O: usize>(
    len: usize,
    src: &[&[f32]; I],
    dst: &mut [&mut [f32]; O],
    f: impl Fn([f32; I]) -> [f32; O],
) {
    map_columns(len, src, f, |j0, count, outs| {
        for (d, v) in dst.iter_mut().zip(outs) {
            d[j0..j0 + count].copy_from_slice(&v[..count]);
        }
    });
}

/// Splits `groups` (`N` values per column group) into its `N` phases:
/// `phase[r][j] = groups[N j + r]` for the `groups.len() / N` groups (each phase at least that
/// long).
#[inline(always)]
fn split_phases<const N: usize>(groups: &[f32], mut phases: [&mut [f32]; N]) {
    let (groups, _) = groups.as_chunks::<N>();
    let n = groups.len();
    for phase in &mut phases {
        *phase = &mut std::mem::take(phase)[..n];
    }
    for (j, group) in groups.iter().enumerate() {
        scatter(&mut phases, j, *group);
    }
}

widest! {
    /// `V = B^T d B` for the tiles of tile rows `r0..r1` of one image `[C_in, H, W]`, read
    /// padded (the patch of tile `(ty, tx)` is padded rows `M ty .. M ty + T - 1`, columns
    /// `M tx .. M tx + T - 1`), into `v [T^2, C_in, (r1 - r0) tw]`; `work` is scratch of
    /// [`work_len`] values.
    ///
    /// The `T` input rows of a tile row are first split into their `M` column phases (columns
    /// `M k + r`), so that `B^T` over the rows and `B` over the columns are loops along a row
    /// with unit stride.
    fn transform_input[const M: usize, const T: usize, K: Tiling<M, T>][M, T, K](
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
        let n = tw + 1;
        let (phases, combos) = work[..2 * T * M * n].split_at_mut(T * M * n);
        for c in 0..c_in {
            for ty in r0..r1 {
                // phases[(k M + r) n + j] = padded row M ty + k, column M j + r (columns past
                // the last patch are zero, as any column past the image's right padding).
                for k in 0..T {
                    let split = &mut phases[k * M * n..(k + 1) * M * n];
                    let Some(row) = image.row(c, M * ty + k) else {
                        split.fill(0.0);
                        continue;
                    };
                    // Groups wholly inside the image row are split straight from it, the
                    // others (in the padding or across its edge) column by column.
                    let (inside, body) = row.inside(M, n);
                    split_phases(body, parts_mut::<M>(split, n, inside.start, inside.len()));
                    let mut f = parts_mut::<M>(split, n, 0, n);
                    for j in (0..inside.start).chain(inside.end..n) {
                        scatter(&mut f, j, std::array::from_fn(|r| row.at(M * j + r)));
                    }
                }
                // B^T over the rows: combos[(i M + r) n + j].
                for r in 0..M {
                    let p = parts::<T>(phases, M * n, r * n, n);
                    let mut o = parts_mut::<T>(combos, M * n, r * n, n);
                    map_into(n, &p, &mut o, K::bt);
                }
                // B over the columns: columns M tx .. M tx + T - 1 are phases 0..M at tx and
                // phases 0..T - M at tx + 1.
                let off = c * tiles + (ty - r0) * tw;
                for i in 0..T {
                    let q = &combos[i * M * n..(i + 1) * M * n];
                    let mut cols: [&[f32]; T] = [&[]; T];
                    for (k, col) in cols.iter_mut().enumerate() {
                        let (phase, next) = (k % M, k / M);
                        *col = &q[phase * n + next..phase * n + next + tw];
                    }
                    let group = &mut v[i * T * chunk..(i + 1) * T * chunk];
                    let mut d = parts_mut::<T>(group, chunk, off, tw);
                    map_into(tw, &cols, &mut d, K::bt);
                }
            }
        }
    }
}

widest! {
    /// `Y = A^T M A` for output channel `co` of a band: `m [T^2, C_out, band_rows tw]` into
    /// `dst`, the band's `rows` output rows of that channel (of `ow` each), plus `add`; `band`
    /// is `[tiles, tw, band_rows, ow, rows]`; `work` is scratch of at least `M T tw` values.
    fn transform_output[const M: usize, const T: usize, K: Tiling<M, T>][M, T, K](
        m: &[f32],
        co: usize,
        c_out: usize,
        band: [usize; 5],
        add: f32,
        dst: &mut [MaybeUninit<f32>],
        work: &mut [f32],
    ) {
        let [tiles, tw, band_rows, ow, rows] = band;
        let full = ow / M;
        for r in 0..band_rows {
            let base = r * tw;
            // A^T over the rows: s[(l T + j) tw + tx] for output row l of the tile.
            let s = &mut work[..M * T * tw];
            for j in 0..T {
                let mut points: [&[f32]; T] = [&[]; T];
                for (i, point) in points.iter_mut().enumerate() {
                    let start = ((i * T + j) * c_out + co) * tiles + base;
                    *point = &m[start..start + tw];
                }
                let mut o = parts_mut::<M>(s, T * tw, j * tw, tw);
                map_into(tw, &points, &mut o, K::at);
            }
            // A over the columns, written out interleaved (columns M tx .. M tx + M - 1).
            for l in 0..M {
                let y = M * r + l;
                if y >= rows {
                    break;
                }
                let t = &s[l * T * tw..(l + 1) * T * tw];
                let out = &mut dst[y * ow..(y + 1) * ow];
                let (groups, rest) = out.as_chunks_mut::<M>();
                // The tile partly past the right edge (when ow is no multiple of M) comes after.
                let cols = parts::<T>(t, tw, 0, full);
                map_columns(full, &cols, K::at, |tx0, count, ys| {
                    for (l, group) in groups[tx0..tx0 + count].iter_mut().enumerate() {
                        for (o, y) in group.iter_mut().zip(ys) {
                            *o = MaybeUninit::new(y[l] + add);
                        }
                    }
                });
                if !rest.is_empty() {
                    let y = K::at(gather(&parts::<T>(t, tw, 0, tw), full));
                    for (o, v) in rest.iter_mut().zip(y) {
                        *o = MaybeUninit::new(v + add);
                    }
                }
            }
        }
    }
}

widest! {
    /// `P = A dY A^T` for the `M x M` tiles of tile rows `r0..r1` of one image's output
    /// gradient `[C_out, OH, OW]` (zeros past its edges), into `p [T^2, C_out, (r1 - r0) tw]`;
    /// `size` is `[C_out, OH, OW]`, `rows` `[tw, r0, r1]`; `work` is scratch of at least
    /// `(M + T) M tw` values.
    fn transform_grad[const M: usize, const T: usize, K: Tiling<M, T>][M, T, K](
        grad: &[f32],
        size: [usize; 3],
        rows: [usize; 3],
        p: &mut [f32],
        work: &mut [f32],
    ) {
        let [c_out, oh, ow] = size;
        let [tw, r0, r1] = rows;
        let tiles = (r1 - r0) * tw;
        let chunk = c_out * tiles;
        let full = ow / M;
        let (phases, combos) = work[..(M + T) * M * tw].split_at_mut(M * M * tw);
        for co in 0..c_out {
            let plane = &grad[co * oh * ow..(co + 1) * oh * ow];
            for ty in r0..r1 {
                // phases[(k M + r) tw + tx] = row M ty + k, column M tx + r (zero past the
                // edges).
                for k in 0..M {
                    let y = M * ty + k;
                    let split = &mut phases[k * M * tw..(k + 1) * M * tw];
                    if y >= oh {
                        split.fill(0.0);
                        continue;
                    }
                    let row = &plane[y * ow..(y + 1) * ow];
                    split_phases(&row[..M * full], parts_mut::<M>(split, tw, 0, full));
                    if full < tw {
                        let tail = &row[M * full..];
                        let mut f = parts_mut::<M>(split, tw, 0, tw);
                        let last = std::array::from_fn(|r| tail.get(r).copied().unwrap_or(0.0));
                        scatter(&mut f, full, last);
                    }
                }
                // A over the rows: combos[(i M + r) tw + tx].
                for r in 0..M {
                    let q = parts::<M>(phases, M * tw, r * tw, tw);
                    let mut o = parts_mut::<T>(combos, M * tw, r * tw, tw);
                    map_into(tw, &q, &mut o, K::a);
                }
                // A over the columns.
                let off = co * tiles + (ty - r0) * tw;
                for i in 0..T {
                    let c = parts::<M>(&combos[i * M * tw..(i + 1) * M * tw], tw, 0, tw);
                    let group = &mut p[i * T * chunk..(i + 1) * T * chunk];
                    let mut d = parts_mut::<T>(group, chunk, off, tw);
                    map_into(tw, &c, &mut d, K::a);
                }
            }
        }
    }
}
