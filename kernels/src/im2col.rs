//! The general convolution: tiled im2col from the NCHW input, its zero padding implied (whole
//! rows copied at once when the stride is 1, strided rows split into phases first), and one
//! `gemm` per tile that writes straight into the output.
//!
//! Same numbers as any other convolution up to float summation order; [`crate::conv2d`]
//! picks it for every geometry Winograd's algorithms do not take.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::gemm::{SharedMut, TILE_FLOATS, matmul};
use crate::scratch;
use crate::shape::ConvShape;

/// The im2col band of output rows `y0..y1` of one image `[C_in, H, W]` (its zero padding
/// implied, never materialised): `col` becomes `[C_in kh kw, (y1 - y0) OW]` row-major (whole
/// rows copied when the stride is 1); `col` holds exactly that many values.
pub fn im2col(image: &[f32], shape: &ConvShape, y0: usize, y1: usize, col: &mut [f32]) {
    let [_, c_in, h, w] = shape.input;
    let [_, _, _, ow] = shape.output().expect("checked by the caller");
    let [kh, kw] = shape.kernel;
    let [sh, sw] = shape.stride;
    let [dh, dw] = shape.dilation;
    let [ph, pw] = shape.padding;
    let [_, wp] = shape.padded();
    let n = (y1 - y0) * ow;
    debug_assert_eq!(col.len(), shape.patch() * n);
    // The input row of output row `oy` and kernel row `ky`, or `None` in the padding.
    let source_row = |c: usize, oy: usize, ky: usize| {
        let iy = (oy * sh + ky * dh).checked_sub(ph).filter(|&iy| iy < h)?;
        Some(&image[(c * h + iy) * w..(c * h + iy + 1) * w])
    };
    if sw > 1 && dw == 1 {
        // Strided: each padded input row is split once into its `sw` phases (columns
        // `r, r + sw, ..`), then every kernel column is a contiguous copy from phase `kx % sw`
        // at `kx / sw` (instead of `kw` strided gathers of the row).
        let phase_len = wp.div_ceil(sw);
        let mut phases = vec![0.0f32; sw * phase_len];
        let mut row = vec![0.0f32; wp];
        for c in 0..c_in {
            for ky in 0..kh {
                for (i, oy) in (y0..y1).enumerate() {
                    let Some(src) = source_row(c, oy, ky) else {
                        for kx in 0..kw {
                            let r = (c * kh + ky) * kw + kx;
                            col[r * n + i * ow..r * n + (i + 1) * ow].fill(0.0);
                        }
                        continue;
                    };
                    // The borders of `row` stay zero: only the middle is ever written.
                    row[pw..pw + w].copy_from_slice(src);
                    split_phases(&row, sw, &mut phases, phase_len);
                    for kx in 0..kw {
                        let r = (c * kh + ky) * kw + kx;
                        let start = (kx % sw) * phase_len + kx / sw;
                        col[r * n + i * ow..r * n + (i + 1) * ow]
                            .copy_from_slice(&phases[start..start + ow]);
                    }
                }
            }
        }
        return;
    }
    for c in 0..c_in {
        for ky in 0..kh {
            for kx in 0..kw {
                let r = (c * kh + ky) * kw + kx;
                let dst_row = &mut col[r * n..(r + 1) * n];
                // Output columns whose input column `ox sw + kx dw - pw` is inside the row.
                let shift = kx * dw;
                let lo = pw.saturating_sub(shift).div_ceil(sw).min(ow);
                let hi = (w + pw).saturating_sub(shift).div_ceil(sw).clamp(lo, ow);
                for (i, oy) in (y0..y1).enumerate() {
                    let out_row = &mut dst_row[i * ow..(i + 1) * ow];
                    let Some(src) = source_row(c, oy, ky) else {
                        out_row.fill(0.0);
                        continue;
                    };
                    out_row[..lo].fill(0.0);
                    out_row[hi..].fill(0.0);
                    if lo == hi {
                        // The kernel column lies in the padding for every output (a kernel
                        // wider than the input): `first` below would be before the row.
                        continue;
                    }
                    let first = lo * sw + shift - pw;
                    if sw == 1 {
                        out_row[lo..hi].copy_from_slice(&src[first..first + (hi - lo)]);
                    } else {
                        for (j, v) in out_row[lo..hi].iter_mut().enumerate() {
                            *v = src[first + j * sw];
                        }
                    }
                }
            }
        }
    }
}

widest! {
    /// `phases [sw, phase_len]`: phase `r` is `row[r], row[r + sw], ..` (as far as `row`
    /// goes), by pairs for stride 2 so that the loop vectorises (a strided copy stayed scalar:
    /// a fifth of a 3x3 stride-2 convolution of 64 channels).
    fn split_phases(row: &[f32], sw: usize, phases: &mut [f32], phase_len: usize) {
        if sw == 2 {
            let (even, odd) = phases.split_at_mut(phase_len);
            let pairs = row.chunks_exact(2);
            if let [last] = pairs.remainder() {
                even[row.len() / 2] = *last;
            }
            for ((e, o), pair) in even.iter_mut().zip(odd.iter_mut()).zip(pairs) {
                *e = pair[0];
                *o = pair[1];
            }
            return;
        }
        for (r, phase) in phases.chunks_mut(phase_len).enumerate() {
            for (p, &v) in phase.iter_mut().zip(row.iter().skip(r).step_by(sw)) {
                *p = v;
            }
        }
    }
}

/// Columns of a tile's product at least, for a weight larger than a tile's im2col buffer.
const MIN_COLUMNS: usize = 128;

/// Output rows per tile: as many as keep the tile's im2col buffer near [`TILE_FLOATS`], but
/// for a weight larger than that, at least [`MIN_COLUMNS`] columns, in tiles of even height,
/// and then a multiple of the pool's threads where there are fewer than four per thread.
/// Narrow tiles had a large weight's product run at 120-170 GFLOP/s where the big products
/// here run at 400: Depth Anything's 384-channel 3x3 stride-2 layer at 37x37 (19 output
/// columns, one row a tile) took 5.6-5.8 ms and takes 3.7, the discriminator's 4x4 layers at
/// 17x17 and 33x33 1.15-1.7x less (`depth_profile`'s im2col sizes, interleaved); of the
/// sizes measured only the 128 -> 256 4x4 stride-2 layer at 96x96 got slower, by 7%.
fn band_rows(shape: &ConvShape, weight_len: usize, batch: usize) -> usize {
    let [_, _, oh, ow] = shape.output().expect("checked by the caller");
    let rows = shape.band_rows(TILE_FLOATS);
    if weight_len <= TILE_FLOATS || rows * ow >= MIN_COLUMNS || oh == 0 {
        return rows;
    }
    let rows = MIN_COLUMNS.div_ceil(ow.max(1)).clamp(rows, oh);
    let threads = rayon::current_num_threads().max(1);
    let mut tiles = oh.div_ceil(rows) * batch;
    if tiles < 4 * threads {
        tiles = tiles.div_ceil(threads) * threads;
    }
    oh.div_ceil(tiles.div_ceil(batch))
}

/// `out = conv(x, weight) + bias` by im2col + gemm, for any geometry.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, kh, kw]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major. The caller checks that `shape.output()` is `Some`.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let k = shape.patch();
    let spatial = oh * ow;
    let pointwise = shape.pointwise();
    let [_, _, h, w] = shape.input;
    let rows_per_tile = band_rows(shape, c_out * k, batch);
    let tiles = oh.div_ceil(rows_per_tile);
    // Without a bias gemm overwrites the output (it never reads it): the output is left
    // unwritten until then instead of being zero-filled first.
    let read_dst = bias.is_some();
    // Fewer tasks than cores (a small image): each task's gemm uses the pool itself.
    let parallel_gemm = batch * tiles < rayon::current_num_threads();
    let write = |out: &mut [MaybeUninit<f32>]| {
        if let Some(bias) = bias {
            out.par_chunks_mut(spatial.max(1))
                .enumerate()
                .for_each(|(i, plane)| plane.fill(MaybeUninit::new(bias[i % c_out])));
        }
        let dst = SharedMut(out.as_mut_ptr().cast::<f32>());
        // One task per (image, band of output rows): small late layers still fill every core.
        (0..batch * tiles)
            .into_par_iter()
            .for_each_init(scratch::scratch, |col, task| {
                let (b, tile) = (task / tiles, task % tiles);
                let input = &x[b * c_in * h * w..(b + 1) * c_in * h * w];
                let out_base = b * c_out * spatial;
                let y0 = tile * rows_per_tile;
                let y1 = (y0 + rows_per_tile).min(oh);
                let n = (y1 - y0) * ow;
                let rhs: &[f32] = if pointwise {
                    &input[y0 * ow..]
                } else {
                    let col = col.get(k * n);
                    im2col(input, shape, y0, y1, col);
                    col
                };
                // Row stride of the right-hand side: a pointwise input is the image itself.
                let rhs_rs = if pointwise { spatial } else { n };
                // SAFETY: `dst` points to `out`, alive for the whole loop; this tile writes the
                // columns `y0 * ow .. y1 * ow` of every output channel of batch `b` and no other
                // task writes those. `weight` is `[c_out, k]` row-major, `rhs` is `[k, n]` with
                // row stride `rhs_rs`, both long enough for the strides given.
                unsafe {
                    matmul(
                        [c_out, n, k],
                        dst.get().add(out_base + y0 * ow),
                        spatial,
                        read_dst,
                        (weight.as_ptr(), k, 1),
                        (rhs.as_ptr(), rhs_rs, 1),
                        parallel_gemm,
                    );
                }
            });
    };
    // SAFETY: the tasks cover every (image, band of output rows) and their gemms write all
    // `c_out` rows of their columns (reading them, with `read_dst`, only where the bias was
    // written first; gemm never reads the output otherwise).
    unsafe { scratch::written_by(batch * c_out * spatial, write) }
}
