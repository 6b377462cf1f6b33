//! Winograd's minimal filtering for the 3x3 stride-1 convolutions that make up most of the
//! networks (Lavin & Gray, CVPR 2016): F(2x2, 3x3) ([`f2`]) and F(4x4, 3x3) ([`f4`]); and for
//! the 5x5 stride-1 ones, F(2x2, 5x5) ([`f2k5`], forward only); for the 1x5 and 5x1 ones,
//! F(4, 5) along one axis ([`line`], forward only). They share this driver: the
//! kernel transforms' loop and regrouping, the forward's band loop ([`forward`]: input
//! transform, per-point gemms, output transform), and the weight gradient's per-point gemms.
//! A small image is one band whose input transform runs by groups of channels and whose gemms
//! and output transforms run side by side.
//! Which form takes a convolution is [`crate::dispatch`]'s choice.

pub mod f2;
pub mod f2k5;
pub mod f4;
pub mod line;

use std::mem::MaybeUninit;
use std::ops::Range;

use rayon::prelude::*;

use crate::bands::band_tasks;
use crate::gemm::{SharedMut, matmul};
use crate::padding::PaddedImage;
use crate::scratch::{self, Scratch};
use crate::shape::ConvShape;

/// `U = G g G^T` for every (output, input) channel pair, as `points` matrices `[C_out, C_in]`:
/// `rows(g, C_in, dst)` transforms one output channel's kernels `g [C_in, taps]` into
/// `dst [points, C_in]` (one task each), then the rows are regrouped into place.
pub fn transform_kernels(
    weight: &[f32],
    [c_out, c_in]: [usize; 2],
    [taps, points]: [usize; 2],
    rows: fn(&[f32], usize, &mut [f32]),
) -> Vec<f32> {
    let mut per_out = vec![0.0f32; c_out * points * c_in];
    per_out
        .par_chunks_mut(points * c_in)
        .enumerate()
        .for_each(|(co, dst)| rows(&weight[co * c_in * taps..(co + 1) * c_in * taps], c_in, dst));
    regroup(&per_out, points, c_out, c_in)
}

/// A Winograd form's tiling, as [`forward`] runs it.
pub struct Tiling {
    /// Outputs per tile, `[rows, columns]` (`[m, m]` of F(m x m, r x r); `[1, m]` or `[m, 1]`
    /// of a form along one axis).
    pub tile: [usize; 2],
    /// Transform points per tile, `(m + r - 1)^2`.
    pub points: usize,
    /// Tiles per band of tile rows on a larger image (the gemms' width).
    pub band_tiles: usize,
    /// Fewer tiles than this per image make the image one band whose gemms run side by side
    /// (four bands of a few tiles each would pack all of `U` for gemms a few tiles wide).
    pub small_tiles: usize,
    /// Scratch values either transform may use, for `tw` tiles a row.
    pub work: fn(usize) -> usize,
}

/// A form's input transform, `(image, channels, tw, r0, r1, v, work)`: `V = B^T d B` of the
/// image's `channels` over tile rows `r0..r1`, into `v[xi] [channels.len(), (r1 - r0) tw]` for
/// each transform point `xi` (the rows of those channels in `V_xi`, [`point_parts`]).
pub type InputTransform =
    fn(PaddedImage<'_>, Range<usize>, usize, usize, usize, &mut [&mut [f32]], &mut [f32]);

/// `v [points, C, tiles]` as its `points` parts `[C, tiles]`, the `v` argument of an
/// [`InputTransform`] of all `C` channels.
pub fn point_parts(v: &mut [f32], points: usize, part: usize) -> Vec<&mut [f32]> {
    v[..points * part].chunks_exact_mut(part).collect()
}

/// The rows `off..off + len` of the first `N` of `points` (panics when there are fewer), as
/// slices of exactly `len` (so that loops over them need no bounds checks and vectorise). A
/// plain loop, which inlines.
#[inline(always)]
pub(super) fn point_rows<'a, const N: usize>(
    points: &'a mut [&mut [f32]],
    off: usize,
    len: usize,
) -> [&'a mut [f32]; N] {
    let mut rows: [&mut [f32]; N] = std::array::from_fn(|_| <&mut [f32]>::default());
    for (row, point) in rows.iter_mut().zip(&mut points[..N]) {
        *row = &mut point[off..off + len];
    }
    rows
}

/// `outs[o][j] = f([ins[0][j], .., ins[I - 1][j]])[o]` for `j < len`: by blocks of eight
/// values copied into arrays first, then the last few one by one. A block compiles to
/// whole-register arithmetic with no check that the outputs alias the inputs. The plain loop
/// over `len` vectorised only past such a check: in a microbenchmark of the B^T pass it took
/// 2x the blocks' time a tile at 8 and 16 values and 1.2x at 33, and 0.9x at 64; in the
/// transforms every layer measured got faster (`f4_layers`, 64 -> 2 at 256x256 included).
/// Panics when a slice is shorter than `len`.
#[inline(always)]
pub(super) fn by_lanes<const I: usize, const O: usize>(
    ins: [&[f32]; I],
    outs: [&mut [f32]; O],
    len: usize,
    f: impl Fn([f32; I]) -> [f32; O],
) {
    let whole = len - len % 8;
    let mut b = 0;
    while b < whole {
        let mut x = [[0.0f32; 8]; I];
        for i in 0..I {
            x[i].copy_from_slice(&ins[i][b..b + 8]);
        }
        let mut y = [[0.0f32; 8]; O];
        for k in 0..8 {
            let mut a = [0.0f32; I];
            for i in 0..I {
                a[i] = x[i][k];
            }
            let r = f(a);
            for o in 0..O {
                y[o][k] = r[o];
            }
        }
        for o in 0..O {
            outs[o][b..b + 8].copy_from_slice(&y[o]);
        }
        b += 8;
    }
    for j in whole..len {
        let mut a = [0.0f32; I];
        for i in 0..I {
            a[i] = ins[i][j];
        }
        let r = f(a);
        for o in 0..O {
            outs[o][j] = r[o];
        }
    }
}

/// Splits `quads` (four values per column group) into its four phases,
/// `phases[r][j] = quads[4 j + r]`, for the `quads.len() / 4` groups (each phase at least that
/// long): the column phases F(4x4, 3x3) and F(4, 5) read their rows in.
///
/// On AVX2 by blocks of eight groups, each a 4 x 8 transpose in registers, then the last few
/// one by one. A plain loop vectorised only from 48 groups on (its aliasing checks), so every
/// image narrower than about 190 columns went scalar; the block loop as plain code did not
/// vectorise at all. Measured (`kernels --example f4_layers`, interleaved in one process, medians
/// of 31): F(4x4, 3x3) 128 -> 32 at 128x128 5.2 -> 4.5 ms, 128 -> 64 at 128x128 8.5 -> 7.5 ms,
/// 64 -> 2 at 256x256 3.8 -> 3.3 ms, 128 -> 128 at 128x128 14.8 -> 12.8 ms; the layers with
/// more output channels per input value unchanged.
#[inline(always)]
pub(super) fn split_phases(quads: &[f32], [f0, f1, f2, f3]: [&mut [f32]; 4]) {
    let (quads, _) = quads.as_chunks::<4>();
    let n = quads.len();
    let (f0, f1, f2, f3) = (&mut f0[..n], &mut f1[..n], &mut f2[..n], &mut f3[..n]);
    #[allow(unused_mut)]
    let mut whole = 0;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        whole = unsafe { split_blocks_avx2(quads, [&mut *f0, &mut *f1, &mut *f2, &mut *f3]) };
    }
    for j in whole..n {
        let [a, b, c, d] = quads[j];
        (f0[j], f1[j], f2[j], f3[j]) = (a, b, c, d);
    }
}

/// [`split_phases`] of the first `8 floor(n / 8)` of the `n` groups (each phase at least `n`
/// long), eight at a time; returns how many it split.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn split_blocks_avx2(quads: &[[f32; 4]], [f0, f1, f2, f3]: [&mut [f32]; 4]) -> usize {
    use std::arch::x86_64::*;
    let (blocks, _) = quads.as_chunks::<8>();
    let (o0, _) = f0.as_chunks_mut::<8>();
    let (o1, _) = f1.as_chunks_mut::<8>();
    let (o2, _) = f2.as_chunks_mut::<8>();
    let (o3, _) = f3.as_chunks_mut::<8>();
    // After the two unpacks a phase's register holds groups 0 2 4 6 | 1 3 5 7.
    let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    let mut done = 0;
    for ((((q, o0), o1), o2), o3) in blocks.iter().zip(o0).zip(o1).zip(o2).zip(o3) {
        let p = q.as_ptr().cast::<f32>();
        // SAFETY: `q` is 32 consecutive values and each `o` 8.
        unsafe {
            let r0 = _mm256_loadu_ps(p);
            let r1 = _mm256_loadu_ps(p.add(8));
            let r2 = _mm256_loadu_ps(p.add(16));
            let r3 = _mm256_loadu_ps(p.add(24));
            let t0 = _mm256_castps_pd(_mm256_unpacklo_ps(r0, r1));
            let t1 = _mm256_castps_pd(_mm256_unpackhi_ps(r0, r1));
            let t2 = _mm256_castps_pd(_mm256_unpacklo_ps(r2, r3));
            let t3 = _mm256_castps_pd(_mm256_unpackhi_ps(r2, r3));
            let phase = |v: __m256d| _mm256_permutevar8x32_ps(_mm256_castpd_ps(v), order);
            _mm256_storeu_ps(o0.as_mut_ptr(), phase(_mm256_unpacklo_pd(t0, t2)));
            _mm256_storeu_ps(o1.as_mut_ptr(), phase(_mm256_unpackhi_pd(t0, t2)));
            _mm256_storeu_ps(o2.as_mut_ptr(), phase(_mm256_unpacklo_pd(t1, t3)));
            _mm256_storeu_ps(o3.as_mut_ptr(), phase(_mm256_unpackhi_pd(t1, t3)));
        }
        done += 8;
    }
    done
}

/// `input` of all `C_in` channels of `image` into `v [points, C_in, tiles]` by groups of
/// channels side by side on the pool: a small image's one band, whose input transform would
/// otherwise run on one core while the others wait for its gemms.
#[allow(clippy::too_many_arguments)]
fn input_by_channels(
    input: InputTransform,
    image: PaddedImage<'_>,
    [c_in, points]: [usize; 2],
    tw: usize,
    [r0, r1]: [usize; 2],
    v: &mut [f32],
    work_len: usize,
) {
    let tiles = (r1 - r0) * tw;
    let v = &mut v[..points * c_in * tiles];
    let groups = (2 * rayon::current_num_threads()).clamp(1, c_in.max(1));
    let base = SharedMut(v.as_mut_ptr());
    (0..groups)
        .into_par_iter()
        .for_each_init(scratch::scratch, |work, g| {
            let (c0, c1) = (g * c_in / groups, (g + 1) * c_in / groups);
            let mut parts: Vec<&mut [f32]> = (0..points)
                .map(|xi| {
                    // SAFETY: `v`, borrowed mutably for this whole loop, holds the `points`
                    // matrices `[C_in, tiles]`; group g's part of each is its rows c0..c1,
                    // which no other group's part overlaps.
                    unsafe {
                        std::slice::from_raw_parts_mut(
                            base.get().add((xi * c_in + c0) * tiles),
                            (c1 - c0) * tiles,
                        )
                    }
                })
                .collect();
            input(image, c0..c1, tw, r0, r1, &mut parts, work.get(work_len));
        });
}

/// A form's output transform, `(m, co, C_out, tiles, tw, band_rows, ow, rows, add, dst, work)`:
/// `Y = A^T M A + add` of output channel `co` from `m [points, C_out, tiles]` into the band's
/// `rows` output rows `dst` of that channel.
pub type OutputTransform = fn(
    &[f32],
    usize,
    usize,
    usize,
    usize,
    usize,
    usize,
    usize,
    f32,
    &mut [MaybeUninit<f32>],
    &mut [f32],
);

/// `out = conv(x, weight) + bias` by a Winograd form, its kernels `u` transformed before: per
/// (image, band of tile rows) task the form's `input` transform, the per-point gemms
/// `M_xi = U_xi V_xi` over the channels, and its `output` transform of each channel's plane. A
/// small image is one band, its gemms side by side; a larger one at least four bands so that
/// every core gets work.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `u [points, C_out, C_in]`, `bias [C_out]`, all row-major; returns
/// `[B, C_out, OH, OW]` row-major.
pub fn forward(
    x: &[f32],
    u: &[f32],
    bias: Option<&[f32]>,
    shape: &ConvShape,
    tiling: &Tiling,
    input: InputTransform,
    output: OutputTransform,
) -> Vec<f32> {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let ([side, across], points) = (tiling.tile, tiling.points);
    // Tiles of side x across outputs; the padded image reads zeros past its end.
    let (th, tw) = (oh.div_ceil(side), ow.div_ceil(across));
    let small = th * tw < tiling.small_tiles;
    let rows_per_band = if small {
        th
    } else {
        (tiling.band_tiles / tw).clamp(1, th.div_ceil(4))
    };
    let band_out = rows_per_band * side * ow;
    let work_len = (tiling.work)(tw);
    // Each task writes output rows [side r0, side r1) of every channel of one image.
    // Every value is written by the output transform (not zero-filled first).
    let write = |out: &mut [MaybeUninit<f32>]| {
        let tasks = band_tasks(out, [c_out, oh * ow], band_out);
        tasks.into_par_iter().for_each_init(
            || std::array::from_fn::<_, 3, _>(|_| scratch::scratch()),
            |[v, m, work], (b, band, mut planes)| {
                let r0 = band * rows_per_band;
                let r1 = (r0 + rows_per_band).min(th);
                let tiles = (r1 - r0) * tw;
                let image = PaddedImage::of(x, shape, b);
                let v = v.get(points * c_in * tiles);
                let m = m.get(points * c_out * tiles);
                if small {
                    input_by_channels(input, image, [c_in, points], tw, [r0, r1], v, work_len);
                } else {
                    let mut parts = point_parts(v, points, c_in * tiles);
                    input(image, 0..c_in, tw, r0, r1, &mut parts, work.get(work_len));
                }
                let gemm =
                    |xi: usize, m_xi: &mut [f32]| point_gemm(xi, [c_out, c_in, tiles], u, v, m_xi);
                let rows = (oh - side * r0).min(side * (r1 - r0));
                let plane =
                    |co: usize, dst: &mut [MaybeUninit<f32>], m: &[f32], work: &mut [f32]| {
                        let add = bias.map_or(0.0, |b| b[co]);
                        output(m, co, c_out, tiles, tw, r1 - r0, ow, rows, add, dst, work);
                    };
                gemms_then_output(
                    m,
                    c_out * tiles,
                    small,
                    gemm,
                    &mut planes,
                    work,
                    work_len,
                    plane,
                );
            },
        );
    };
    // SAFETY: the tasks cover every (image, band) slice of every channel plane, and each
    // output transform writes all of its slice's rows.
    unsafe { scratch::written_by(batch * c_out * oh * ow, write) }
}

/// `[C_out, n, C_in]` as `[n, C_out, C_in]` (both Winograd forms' kernel transforms), whole
/// rows of `C_in` copied.
pub fn regroup(per_out: &[f32], n: usize, c_out: usize, c_in: usize) -> Vec<f32> {
    let mut u = vec![0.0f32; n * c_out * c_in];
    u.par_chunks_mut(c_out * c_in)
        .enumerate()
        .for_each(|(xi, dst)| {
            for (co, row) in dst.chunks_exact_mut(c_in).enumerate() {
                row.copy_from_slice(&per_out[(co * n + xi) * c_in..(co * n + xi + 1) * c_in]);
            }
        });
    u
}

/// `dM_xi (+)= P_xi V_xi^T` for every transform point `xi < points`: `p` is
/// `[points, c_out, tiles]`, `v` `[points, c_in, tiles]` and `acc` `[points, c_out, c_in]`, all
/// row-major; `accumulate` adds to `acc` instead of overwriting it. Panics when a slice is
/// shorter than that.
pub fn weight_gemms(
    points: usize,
    [c_out, c_in, tiles]: [usize; 3],
    p: &[f32],
    v: &[f32],
    acc: &mut [f32],
    accumulate: bool,
) {
    let (p, v) = (&p[..points * c_out * tiles], &v[..points * c_in * tiles]);
    let acc = &mut acc[..points * c_out * c_in];
    for xi in 0..points {
        // SAFETY: the slices above hold the `points` row-major matrices the offsets and
        // strides address (`v` read transposed: row stride 1, column stride `tiles`), and
        // `acc`, borrowed mutably, overlaps neither input.
        unsafe {
            matmul(
                [c_out, c_in, tiles],
                acc.as_mut_ptr().add(xi * c_out * c_in),
                c_in,
                accumulate,
                (p.as_ptr().add(xi * c_out * tiles), tiles, 1),
                (v.as_ptr().add(xi * c_in * tiles), 1, tiles),
                false,
            );
        }
    }
}

/// `M_xi = U_xi V_xi` for transform point `xi`: `u` is `[points, c_out, c_in]`, `v`
/// `[points, c_in, tiles]` and `m_xi` `[c_out, tiles]`, all row-major. Panics when a slice is
/// shorter than that.
pub fn point_gemm(
    xi: usize,
    [c_out, c_in, tiles]: [usize; 3],
    u: &[f32],
    v: &[f32],
    m_xi: &mut [f32],
) {
    let u = &u[xi * c_out * c_in..][..c_out * c_in];
    let v = &v[xi * c_in * tiles..][..c_in * tiles];
    let m_xi = &mut m_xi[..c_out * tiles];
    // SAFETY: the three slices hold exactly the row-major matrices the strides address, and
    // `m_xi`, borrowed mutably, overlaps neither input.
    unsafe {
        matmul(
            [c_out, tiles, c_in],
            m_xi.as_mut_ptr(),
            tiles,
            false,
            (u.as_ptr(), c_in, 1),
            (v.as_ptr(), tiles, 1),
            false,
        );
    }
}

/// The second half of a band in both Winograd forwards: `gemm(xi, m_xi)` for each transform
/// point's slice `m_xi` (`per_xi` values of `m`), then `output(co, plane, m, work)` for each
/// channel's plane of the band (`work` scratch of `work_len` values); all side by side on the
/// pool when `parallel` (a small image's one band), in order otherwise.
#[allow(clippy::too_many_arguments)]
pub fn gemms_then_output(
    m: &mut [f32],
    per_xi: usize,
    parallel: bool,
    gemm: impl Fn(usize, &mut [f32]) + Sync,
    planes: &mut [&mut [MaybeUninit<f32>]],
    work: &mut Scratch,
    work_len: usize,
    output: impl Fn(usize, &mut [MaybeUninit<f32>], &[f32], &mut [f32]) + Sync,
) {
    if parallel {
        m.par_chunks_mut(per_xi)
            .enumerate()
            .for_each(|(xi, m_xi)| gemm(xi, m_xi));
        let m: &[f32] = m;
        planes
            .par_iter_mut()
            .enumerate()
            .for_each_init(scratch::scratch, |work, (co, plane)| {
                output(co, plane, m, work.get(work_len))
            });
    } else {
        for (xi, m_xi) in m.chunks_mut(per_xi).enumerate() {
            gemm(xi, m_xi);
        }
        let work = work.get(work_len);
        for (co, plane) in planes.iter_mut().enumerate() {
            output(co, plane, m, work);
        }
    }
}
