//! The gradients of the convolution, for training: with respect to the input (stride 1: a
//! convolution of the output gradient with the rotated, transposed kernel, [`transposed`];
//! otherwise a gemm into im2col form scattered back, [`col2im_grad`]), the bias, and the
//! weight (for stride-1 layers one gemm per kernel tap over a shifted band of the padded input,
//! [`shifted_weight_grad`]; otherwise one gemm per band of output rows against the band's
//! im2col matrix, [`im2col_weight_grad`]; both summed in a fixed order so that runs repeat
//! exactly). Winograd's weight gradients are in [`crate::winograd`]; [`crate::dispatch`]
//! chooses among them.

use rayon::prelude::*;

use crate::bands::{sum_in_order, sum_over_bands};
use crate::gemm::{TILE_FLOATS, matmul};
use crate::im2col::im2col;
use crate::scratch;
use crate::shape::ConvShape;

/// Whether the input gradient of `shape` is a plain convolution ([`transposed`]): stride 1
/// and padding within the kernel's reach; otherwise it is [`col2im_grad`]. Returns the
/// transposed convolution's padding `d (k - 1) - p`.
pub fn transposable(shape: &ConvShape) -> Option<[usize; 2]> {
    let [kh, kw] = shape.kernel;
    let [dh, dw] = shape.dilation;
    let [ph, pw] = shape.padding;
    let reach = [dh * (kh - 1), dw * (kw - 1)];
    (shape.stride == [1, 1] && ph <= reach[0] && pw <= reach[1])
        .then(|| [reach[0] - ph, reach[1] - pw])
}

/// Stride 1: `grad_x = conv(grad, W')` with `W'[ci, co, ky, kx] = W[co, ci, kh-1-ky, kw-1-kx]`
/// and padding `d (k - 1) - p` (from [`transposable`]), which gives back exactly `[H, W]`:
/// returns `W'` and that convolution's geometry, for the dispatch to run.
pub fn transposed(weight: &[f32], shape: &ConvShape, padding: [usize; 2]) -> (Vec<f32>, ConvShape) {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let [kh, kw] = shape.kernel;
    let mut rotated = vec![0.0f32; weight.len()];
    for co in 0..c_out {
        for ci in 0..c_in {
            for ky in 0..kh {
                for kx in 0..kw {
                    rotated[((ci * c_out + co) * kh + ky) * kw + kx] =
                        weight[((co * c_in + ci) * kh + (kh - 1 - ky)) * kw + (kw - 1 - kx)];
                }
            }
        }
    }
    let transposed = ConvShape {
        input: [batch, c_out, oh, ow],
        c_out: c_in,
        kernel: shape.kernel,
        stride: [1, 1],
        padding,
        dilation: shape.dilation,
    };
    (rotated, transposed)
}

/// Any stride: for each band of output rows, `cols = W^T grad_band` (`[C_in kh kw, n]`), then
/// each column added back at the input position it was read from (one task per input channel:
/// the channels' planes are disjoint).
pub fn col2im_grad(grad: &[f32], weight: &[f32], shape: &ConvShape) -> Vec<f32> {
    let [batch, c_in, h, w] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let [kh, kw] = shape.kernel;
    let [sh, sw] = shape.stride;
    let [dh, dw] = shape.dilation;
    let [ph, pw] = shape.padding;
    let [hp, wp] = shape.padded();
    let k = shape.patch();
    let spatial = oh * ow;
    let rows_per_band = shape.band_rows(4 * TILE_FLOATS);
    let mut padded = scratch::zeroed(batch * c_in * hp * wp);
    let mut col = vec![0.0f32; k * rows_per_band * ow];
    for b in 0..batch {
        let image = &mut padded[b * c_in * hp * wp..(b + 1) * c_in * hp * wp];
        for y0 in (0..oh).step_by(rows_per_band) {
            let y1 = (y0 + rows_per_band).min(oh);
            let n = (y1 - y0) * ow;
            // SAFETY: `col` holds at least `k * n` values, row stride `n`; the left-hand side
            // is `weight` (`[c_out, k]` row-major) read transposed, `[k, c_out]`; the right-hand
            // side is the band's columns of `grad` for image `b`, `[c_out, n]` with row stride
            // `spatial`.
            unsafe {
                matmul(
                    [k, n, c_out],
                    col.as_mut_ptr(),
                    n,
                    false,
                    (weight.as_ptr(), 1, k),
                    (grad.as_ptr().add(b * c_out * spatial + y0 * ow), spatial, 1),
                    true,
                );
            }
            let col = &col[..k * n];
            image
                .par_chunks_mut(hp * wp)
                .enumerate()
                .for_each(|(c, plane)| {
                    for ky in 0..kh {
                        for kx in 0..kw {
                            let row = (c * kh + ky) * kw + kx;
                            let src_row = &col[row * n..(row + 1) * n];
                            for (i, oy) in (y0..y1).enumerate() {
                                let start = (oy * sh + ky * dh) * wp + kx * dw;
                                let src = &src_row[i * ow..(i + 1) * ow];
                                if sw == 1 {
                                    for (d, s) in plane[start..start + ow].iter_mut().zip(src) {
                                        *d += s;
                                    }
                                } else {
                                    for (ox, s) in src.iter().enumerate() {
                                        plane[start + ox * sw] += s;
                                    }
                                }
                            }
                        }
                    }
                });
        }
    }
    if ph == 0 && pw == 0 {
        return padded;
    }
    let mut out = scratch::zeroed(batch * c_in * h * w);
    out.par_chunks_mut(h * w)
        .zip(padded.par_chunks(hp * wp))
        .for_each(|(dst, src)| {
            for y in 0..h {
                let from = (y + ph) * wp + pw;
                dst[y * w..(y + 1) * w].copy_from_slice(&src[from..from + w]);
            }
        });
    out
}

/// `d loss / d bias` from `d loss / d out`: the sums of each output channel's planes.
///
/// # Shapes
/// `grad [B, C_out, OH, OW]` -> `[C_out]`.
pub fn conv2d_bias_grad(grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    let [batch, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let planes: Vec<f64> = grad
        .par_chunks(oh * ow)
        .map(|p| p.iter().map(|&v| v as f64).sum())
        .collect();
    (0..c_out)
        .map(|c| (0..batch).map(|b| planes[b * c_out + c]).sum::<f64>() as f32)
        .collect()
}

/// The weight gradient of a stride-1 convolution without im2col: with the input padded (rows
/// of `wp`) and the output gradient laid out on the same rows (zeros in its `wp - ow` extra
/// columns), the input under kernel tap `(ky, kx)` is the padded input shifted by
/// `ky dh wp + kx dw` values, so each tap's `[C_out, C_in]` slice of the gradient is one gemm
/// whose inner dimension is a whole band of pixels (instead of one gemm per band against a
/// `kh kw` times larger im2col copy). Bands of output rows are copied, with their halo, into
/// per-thread buffers (about `band_floats` values) that stay in cache for the `kh kw` gemms,
/// and summed by [`sum_over_bands`].
pub fn shifted_weight_grad(
    x: &[f32],
    grad: &[f32],
    shape: &ConvShape,
    band_floats: usize,
) -> Vec<f32> {
    let [batch, c_in, h, w] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let [kh, kw] = shape.kernel;
    let [dh, dw] = shape.dilation;
    let [ph, pw] = shape.padding;
    let [_, wp] = shape.padded();
    let taps = kh * kw;
    let halo = dh * (kh - 1);
    let tail = dw * (kw - 1);
    let len = taps * c_out * c_in;
    // Bands of at most `band_floats`.
    let widest = band_floats / ((c_in + c_out) * wp).max(1);
    let sum = sum_over_bands(batch, oh, widest, len, |acc, accumulate, b, y0, y1| {
        let n_rows = y1 - y0;
        let k = n_rows * wp;
        let (mut gbuf, mut xbuf) = (scratch::scratch(), scratch::scratch());
        // The band of the output gradient on rows of `wp`.
        let gs = gbuf.get(c_out * k);
        for co in 0..c_out {
            let src = &grad[((b * c_out + co) * oh + y0) * ow..];
            let dst = &mut gs[co * k..(co + 1) * k];
            for r in 0..n_rows {
                dst[r * wp..r * wp + ow].copy_from_slice(&src[r * ow..(r + 1) * ow]);
                dst[r * wp + ow..(r + 1) * wp].fill(0.0);
            }
        }
        // The padded input rows the band reads, `n_rows + halo` of them, and `tail`
        // zeros after each channel (read only against the zero columns).
        let xs_stride = (n_rows + halo) * wp + tail;
        let xs = xbuf.get(c_in * xs_stride);
        for ci in 0..c_in {
            let plane = &x[(b * c_in + ci) * h * w..(b * c_in + ci + 1) * h * w];
            let dst = &mut xs[ci * xs_stride..(ci + 1) * xs_stride];
            for r in 0..n_rows + halo {
                let row = &mut dst[r * wp..(r + 1) * wp];
                match (y0 + r).checked_sub(ph).filter(|&iy| iy < h) {
                    Some(iy) => {
                        row[..pw].fill(0.0);
                        row[pw..pw + w].copy_from_slice(&plane[iy * w..(iy + 1) * w]);
                        row[pw + w..].fill(0.0);
                    }
                    None => row.fill(0.0),
                }
            }
            dst[(n_rows + halo) * wp..].fill(0.0);
        }
        for ky in 0..kh {
            for kx in 0..kw {
                let t = ky * kw + kx;
                let offset = ky * dh * wp + kx * dw;
                // SAFETY: `acc` holds `taps` row-major `[c_out, c_in]` blocks; the
                // left-hand side is `gs` (`[c_out, k]`, row stride `k`); the
                // right-hand side is `xs` from `offset`, read as `[k, c_in]` (row
                // stride 1, column stride `xs_stride`): its last read is
                // `(c_in - 1) xs_stride + offset + k - 1 < c_in xs_stride`.
                unsafe {
                    matmul(
                        [c_out, c_in, k],
                        acc.as_mut_ptr().add(t * c_out * c_in),
                        c_in,
                        accumulate,
                        (gs.as_ptr(), k, 1),
                        (xs.as_ptr().add(offset), 1, xs_stride),
                        false,
                    );
                }
            }
        }
    });
    // `[taps, C_out, C_in]` -> `[C_out, C_in, kh, kw]`.
    let mut out = vec![0.0f32; c_out * c_in * taps];
    for t in 0..taps {
        for (i, &v) in sum[t * c_out * c_in..(t + 1) * c_out * c_in]
            .iter()
            .enumerate()
        {
            out[i * taps + t] = v;
        }
    }
    out
}

/// The weight gradient of any convolution: one gemm per band of output rows against the
/// band's im2col matrix.
pub fn im2col_weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let [_, _, h, w] = shape.input;
    let k = shape.patch();
    let spatial = oh * ow;
    let pointwise = shape.pointwise();
    let rows_per_band = shape.band_rows(TILE_FLOATS);
    let bands = oh.div_ceil(rows_per_band);
    let tasks = batch * bands;
    let workers = rayon::current_num_threads().clamp(1, tasks.max(1));
    let partial: Vec<Vec<f32>> = (0..workers)
        .into_par_iter()
        .map(|worker| {
            let mut acc = vec![0.0f32; c_out * k];
            let mut col = scratch::scratch();
            for task in (worker..tasks).step_by(workers) {
                let (b, band) = (task / bands, task % bands);
                let image = &x[b * c_in * h * w..(b + 1) * c_in * h * w];
                let y0 = band * rows_per_band;
                let y1 = (y0 + rows_per_band).min(oh);
                let n = (y1 - y0) * ow;
                let (cols, cols_rs): (&[f32], usize) = if pointwise {
                    (&image[y0 * ow..], spatial)
                } else {
                    let col = col.get(k * n);
                    im2col(image, shape, y0, y1, col);
                    (&*col, n)
                };
                // SAFETY: `acc` is `[c_out, k]` row-major; the left-hand side is the band of
                // `grad` for image `b`, `[c_out, n]` with row stride `spatial`; the right-hand
                // side is `cols` (`[k, n]`, row stride `cols_rs`) read transposed, `[n, k]`.
                unsafe {
                    matmul(
                        [c_out, k, n],
                        acc.as_mut_ptr(),
                        k,
                        true,
                        (grad.as_ptr().add(b * c_out * spatial + y0 * ow), spatial, 1),
                        (cols.as_ptr(), 1, cols_rs),
                        false,
                    );
                }
            }
            acc
        })
        .collect();
    sum_in_order(partial, c_out * k)
}
