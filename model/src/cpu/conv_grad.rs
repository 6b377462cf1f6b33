//! The two gradients of the CPU convolution ([`super::conv::conv2d`]), for training on flex:
//! with respect to the input (stride 1: a convolution of the output gradient with the rotated,
//! transposed kernel; otherwise a gemm into im2col form scattered back, col2im) and with
//! respect to the weight (Winograd's tiling transposed for the layers the forward tiles,
//! [`super::winograd4::weight_grad`] and [`super::winograd::weight_grad`]; for other stride-1 layers one gemm per kernel tap over a
//! shifted band of the padded input; otherwise one gemm per band of output rows against the
//! band's im2col matrix; all summed in a fixed order so that runs repeat exactly).

use rayon::prelude::*;

use super::conv::{ConvShape, TILE_FLOATS, conv2d, im2col, matmul};

/// `d loss / d x` from `d loss / d out`.
///
/// # Shapes
/// `grad [B, C_out, OH, OW]`, `weight [C_out, C_in, kh, kw]` -> `[B, C_in, H, W]`, row-major.
pub fn conv2d_input_grad(grad: &[f32], weight: &[f32], shape: &ConvShape) -> Vec<f32> {
    let [kh, kw] = shape.kernel;
    let [dh, dw] = shape.dilation;
    let [ph, pw] = shape.padding;
    let reach = [dh * (kh - 1), dw * (kw - 1)];
    if shape.stride == [1, 1] && ph <= reach[0] && pw <= reach[1] {
        transposed_convolution(grad, weight, shape, [reach[0] - ph, reach[1] - pw])
    } else {
        col2im_grad(grad, weight, shape)
    }
}

/// Stride 1: `grad_x = conv(grad, W')` with `W'[ci, co, ky, kx] = W[co, ci, kh-1-ky, kw-1-kx]`
/// and padding `d (k - 1) - p`, which gives back exactly `[H, W]`.
fn transposed_convolution(
    grad: &[f32],
    weight: &[f32],
    shape: &ConvShape,
    padding: [usize; 2],
) -> Vec<f32> {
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
    conv2d(grad, &rotated, None, &transposed)
}

/// Any stride: for each band of output rows, `cols = W^T grad_band` (`[C_in kh kw, n]`), then
/// each column added back at the input position it was read from (one task per input channel:
/// the channels' planes are disjoint).
fn col2im_grad(grad: &[f32], weight: &[f32], shape: &ConvShape) -> Vec<f32> {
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
    let mut padded = super::scratch::zeroed(batch * c_in * hp * wp);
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
    let mut out = super::scratch::zeroed(batch * c_in * h * w);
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

/// `d loss / d weight` from `d loss / d out`: `sum over images and bands of grad_band cols^T`.
///
/// The bands are dealt to a fixed number of workers round-robin and the workers' sums added in
/// worker order, so the result does not depend on scheduling.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `grad [B, C_out, OH, OW]` -> `[C_out, C_in, kh, kw]`, row-major.
pub fn conv2d_weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
    if super::winograd4_enabled() && super::winograd4::applies(shape) {
        return super::winograd4::weight_grad(x, grad, shape);
    }
    if super::winograd_enabled() && super::winograd::applies(shape) {
        return super::winograd::weight_grad(x, grad, shape);
    }
    if shape.stride == [1, 1] && !shape.pointwise() {
        // Both copies of a band together about 2 MiB.
        return shifted_weight_grad(x, grad, shape, 4 * TILE_FLOATS);
    }
    im2col_weight_grad(x, grad, shape)
}

/// The weight gradient of a stride-1 convolution without im2col: with the input padded (rows
/// of `wp`) and the output gradient laid out on the same rows (zeros in its `wp - ow` extra
/// columns), the input under kernel tap `(ky, kx)` is the padded input shifted by
/// `ky dh wp + kx dw` values, so each tap's `[C_out, C_in]` slice of the gradient is one gemm
/// whose inner dimension is a whole band of pixels (instead of one gemm per band against a
/// `kh kw` times larger im2col copy). Bands of output rows are copied, with their halo, into
/// per-thread buffers (about `band_floats` values) that stay in cache for the `kh kw` gemms,
/// and summed by [`sum_over_bands`].
fn shifted_weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape, band_floats: usize) -> Vec<f32> {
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
        let (mut gbuf, mut xbuf) = (super::scratch::scratch(), super::scratch::scratch());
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
fn im2col_weight_grad(x: &[f32], grad: &[f32], shape: &ConvShape) -> Vec<f32> {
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
            let mut col = super::scratch::scratch();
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

/// The weight-gradient reduction of the banded paths: each image's `rows` (output or tile
/// rows) cut into bands of at most `widest` rows, at least enough for every worker, of equal
/// height; the bands dealt to a fixed number of workers round-robin, each worker adding
/// `band(acc, accumulate, image, r0, r1)` into its own `len` values (`accumulate` is false on
/// its first band: overwrite), and the workers' sums added in worker order, so the result does
/// not depend on scheduling.
pub(super) fn sum_over_bands(
    batch: usize,
    rows: usize,
    widest: usize,
    len: usize,
    band: impl Fn(&mut [f32], bool, usize, usize, usize) + Sync,
) -> Vec<f32> {
    let threads = rayon::current_num_threads().max(1);
    let widest = widest.clamp(1, rows);
    let per_image = rows
        .div_ceil(widest)
        .max(threads.div_ceil(batch.max(1)))
        .min(rows);
    let height = rows.div_ceil(per_image);
    let bands = rows.div_ceil(height);
    let tasks = batch * bands;
    let workers = threads.clamp(1, tasks.max(1));
    let partial: Vec<Vec<f32>> = (0..workers)
        .into_par_iter()
        .map(|worker| {
            let mut acc = vec![0.0f32; len];
            for (i, task) in (worker..tasks).step_by(workers).enumerate() {
                let (b, k) = (task / bands, task % bands);
                let r0 = k * height;
                band(&mut acc, i > 0, b, r0, (r0 + height).min(rows));
            }
            acc
        })
        .collect();
    sum_in_order(partial, len)
}

/// The workers' partial sums added in worker order (so the result does not depend on
/// scheduling); `len` zeros when there are none.
fn sum_in_order(partial: Vec<Vec<f32>>, len: usize) -> Vec<f32> {
    let mut partial = partial.into_iter();
    let mut sum = partial.next().unwrap_or_else(|| vec![0.0; len]);
    for p in partial {
        for (s, v) in sum.iter_mut().zip(p) {
            *s += v;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::tests::{NETWORK_CASES, shape, values};

    /// Both gradients from the definition: `out[b, co, oy, ox] += x[b, ci, iy, ix] w[co, ci, ky, kx]`.
    fn reference(x: &[f32], w: &[f32], g: &[f32], s: &ConvShape) -> (Vec<f32>, Vec<f32>) {
        let [batch, c_in, h, wd] = s.input;
        let [_, c_out, oh, ow] = s.output().unwrap();
        let [kh, kw] = s.kernel;
        let mut gx = vec![0.0f64; x.len()];
        let mut gw = vec![0.0f64; w.len()];
        for b in 0..batch {
            for co in 0..c_out {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let gv = g[((b * c_out + co) * oh + oy) * ow + ox] as f64;
                        for ci in 0..c_in {
                            for ky in 0..kh {
                                for kx in 0..kw {
                                    let iy = (oy * s.stride[0] + ky * s.dilation[0]) as isize
                                        - s.padding[0] as isize;
                                    let ix = (ox * s.stride[1] + kx * s.dilation[1]) as isize
                                        - s.padding[1] as isize;
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= wd as isize {
                                        continue;
                                    }
                                    let xi = ((b * c_in + ci) * h + iy as usize) * wd + ix as usize;
                                    let wi = ((co * c_in + ci) * kh + ky) * kw + kx;
                                    gx[xi] += gv * w[wi] as f64;
                                    gw[wi] += gv * x[xi] as f64;
                                }
                            }
                        }
                    }
                }
            }
        }
        let f = |v: Vec<f64>| v.into_iter().map(|v| v as f32).collect();
        (f(gx), f(gw))
    }

    #[test]
    fn both_gradients_match_the_definition_for_every_geometry_the_networks_use() {
        let extra = [
            // Dilation 2, padding beyond the kernel's reach, many channels.
            ([1, 4, 12, 10], 3, [3, 3], [1, 1], [2, 2], [2, 2]),
            ([1, 4, 7, 7], 3, [3, 3], [1, 1], [3, 3], [1, 1]),
            // Winograd's domain (3x3, stride 1, >= 64 channels): odd sizes, paddings 0..2,
            // the smallest outputs, batch 2, many bands.
            ([2, 64, 33, 40], 32, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 64, 9, 11], 70, [3, 3], [1, 1], [0, 0], [1, 1]),
            ([1, 96, 5, 6], 8, [3, 3], [1, 1], [2, 2], [1, 1]),
            ([1, 64, 1, 1], 5, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 64, 3, 4], 3, [3, 3], [1, 1], [0, 0], [1, 1]),
            ([1, 64, 70, 37], 4, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([3, 128, 8, 8], 16, [3, 3], [1, 1], [1, 1], [1, 1]),
            // F(4x4, 3x3)'s (a padded input of 6x6 or more): sizes not a multiple of 4, no
            // padding, the smallest patch, many bands.
            ([1, 64, 13, 7], 6, [3, 3], [1, 1], [0, 0], [1, 1]),
            ([2, 128, 10, 9], 5, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 64, 4, 4], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 64, 90, 22], 4, [3, 3], [1, 1], [1, 1], [1, 1]),
            // Kernels wider or taller than the input (kernel columns that only read padding).
            ([1, 3, 1, 1], 4, [5, 5], [1, 1], [2, 2], [1, 1]),
            ([1, 2, 1, 3], 2, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 2, 2, 1], 3, [5, 5], [1, 1], [2, 2], [1, 1]),
            ([1, 2, 1, 2], 2, [3, 3], [2, 2], [1, 1], [1, 1]),
        ];
        for case in NETWORK_CASES.into_iter().chain(extra) {
            let shape = shape(case);
            let (input, c_out, kernel, ..) = case;
            let out = shape.output().unwrap();
            let x = values(input.iter().product(), 1);
            let w = values(c_out * input[1] * kernel[0] * kernel[1], 2);
            let g = values(out.iter().product(), 3);
            let (want_x, want_w) = reference(&x, &w, &g, &shape);
            let got_x = conv2d_input_grad(&g, &w, &shape);
            let got_w = conv2d_weight_grad(&x, &g, &shape);
            let err_x = crate::cpu::tests::max_abs_diff(&got_x, &want_x);
            let err_w = crate::cpu::tests::max_abs_diff(&got_w, &want_w);
            let scale = want_w.iter().fold(1.0f32, |m, v| m.max(v.abs()));
            // F(4x4, 3x3)'s transforms round more.
            let tolerance = if super::super::winograd4::applies(&shape) {
                4e-5
            } else {
                1e-5
            };
            assert!(err_x < 1e-4, "{shape:?}: input grad max |diff| {err_x}");
            assert!(
                err_w < tolerance * scale,
                "{shape:?}: weight grad max |diff| {err_w} (max |dW| {scale})"
            );
            // F(4x4, 3x3) explicitly (training uses it only when asked, and only on images of
            // enough tiles), on every shape it computes.
            if super::super::winograd4::fits(&shape) {
                let got = super::super::winograd4::weight_grad(&x, &g, &shape);
                let err = crate::cpu::tests::max_abs_diff(&got, &want_w);
                assert!(err < 4e-5 * scale, "F(4x4) {shape:?}: weight grad {err}");
            }
            // F(2x2, 3x3) too, on every shape it computes.
            if super::super::winograd::fits(&shape) {
                let got = super::super::winograd::weight_grad(&x, &g, &shape);
                let err = crate::cpu::tests::max_abs_diff(&got, &want_w);
                assert!(err < 1e-5 * scale, "F(2x2) {shape:?}: weight grad {err}");
            }
        }
    }

    #[test]
    fn the_shifted_weight_gradient_equals_im2col_over_many_bands() {
        for (input, c_out, kernel, padding, dilation) in [
            ([2, 6, 17, 13], 5, [3, 3], [1, 1], [1, 1]),
            ([1, 3, 11, 9], 4, [5, 3], [2, 0], [1, 2]),
        ] {
            let shape = ConvShape {
                input,
                c_out,
                kernel,
                stride: [1, 1],
                padding,
                dilation,
            };
            let x = values(input.iter().product(), 6);
            let g = values(shape.output().unwrap().iter().product(), 7);
            let want = im2col_weight_grad(&x, &g, &shape);
            // One output row per band up to all of them in one.
            for band in [1, 40, 200, 1 << 20] {
                let got = shifted_weight_grad(&x, &g, &shape, band);
                let err = crate::cpu::tests::max_abs_diff(&got, &want);
                assert!(err < 1e-4, "{shape:?}, bands of {band}: {err}");
            }
        }
    }

    #[test]
    fn the_weight_gradient_repeats_exactly() {
        // The shifted gemms, then Winograd's tiles (F(2x2), and F(4x4) explicitly).
        for c_in in [16, 64, 128] {
            let shape = ConvShape {
                input: [2, c_in, 40, 33],
                c_out: 8,
                kernel: [3, 3],
                stride: [1, 1],
                padding: [1, 1],
                dilation: [1, 1],
            };
            let x = values(2 * c_in * 40 * 33, 4);
            let g = values(2 * 8 * 40 * 33, 5);
            let first = conv2d_weight_grad(&x, &g, &shape);
            for _ in 0..3 {
                assert_eq!(conv2d_weight_grad(&x, &g, &shape), first);
            }
            if super::super::winograd4::fits(&shape) {
                let first = super::super::winograd4::weight_grad(&x, &g, &shape);
                for _ in 0..3 {
                    assert_eq!(super::super::winograd4::weight_grad(&x, &g, &shape), first);
                }
            }
        }
    }
}
