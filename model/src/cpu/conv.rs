//! A direct CPU 2D convolution: tiled im2col from the NCHW input, its zero padding implied
//! (whole rows copied at once when the stride is 1, strided rows split into phases first), and
//! one `gemm` per tile that writes straight into the output.
//!
//! Same numbers as any other convolution up to float summation order; used by
//! [`crate::cpu::conv2d`] on the flex device (and by its backward, [`super::conv_grad`]).

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// The geometry of a convolution (square or not; symmetric padding, groups = 1).
#[derive(Clone, Copy, Debug)]
pub struct ConvShape {
    /// Input `[B, C_in, H, W]`.
    pub input: [usize; 4],
    /// Output channels.
    pub c_out: usize,
    /// Kernel `[kh, kw]`.
    pub kernel: [usize; 2],
    /// Stride `[sh, sw]`.
    pub stride: [usize; 2],
    /// Zero padding on each side `[ph, pw]`.
    pub padding: [usize; 2],
    /// Dilation `[dh, dw]`.
    pub dilation: [usize; 2],
}

impl ConvShape {
    /// The output `[B, C_out, OH, OW]`, or `None` when the kernel does not fit.
    pub fn output(&self) -> Option<[usize; 4]> {
        let [b, _, h, w] = self.input;
        let size = |n: usize, k: usize, s: usize, p: usize, d: usize| {
            let span = d * (k - 1) + 1;
            (n + 2 * p >= span && s > 0).then(|| (n + 2 * p - span) / s + 1)
        };
        let oh = size(
            h,
            self.kernel[0],
            self.stride[0],
            self.padding[0],
            self.dilation[0],
        )?;
        let ow = size(
            w,
            self.kernel[1],
            self.stride[1],
            self.padding[1],
            self.dilation[1],
        )?;
        Some([b, self.c_out, oh, ow])
    }

    /// The zero-padded input size `[H + 2 ph, W + 2 pw]`.
    pub(super) fn padded(&self) -> [usize; 2] {
        [
            self.input[2] + 2 * self.padding[0],
            self.input[3] + 2 * self.padding[1],
        ]
    }

    /// Rows of the im2col matrix, `C_in kh kw`.
    pub(super) fn patch(&self) -> usize {
        self.input[1] * self.kernel[0] * self.kernel[1]
    }

    /// Output rows per im2col band of at most `floats` values (at least one row).
    pub(super) fn band_rows(&self, floats: usize) -> usize {
        let [_, _, oh, ow] = self.output().expect("checked by the caller");
        (floats / (self.patch() * ow).max(1)).clamp(1, oh)
    }

    /// A 1x1 convolution without stride or padding: the im2col matrix is the image itself.
    pub(super) fn pointwise(&self) -> bool {
        self.kernel == [1, 1] && self.stride == [1, 1] && self.padding == [0, 0]
    }
}

/// Floats of im2col buffer per tile (about 2 MiB: stays in a core's L2 with the gemm panels).
pub(super) const TILE_FLOATS: usize = 1 << 17;

/// A raw pointer that rayon tasks may share; every task writes a disjoint set of elements.
#[derive(Clone, Copy)]
pub(super) struct SharedMut(pub(super) *mut f32);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

impl SharedMut {
    /// The pointer (a method, so closures capture the `Sync` wrapper, not the raw field).
    pub(super) fn get(&self) -> *mut f32 {
        self.0
    }
}

/// A strided matrix operand of [`matmul`]: `(first element, row stride, column stride)`.
pub(super) type Strided = (*const f32, usize, usize);

/// `dst = lhs rhs`, or `dst += lhs rhs` when `accumulate`: `dst [m, n]` (row stride `dst_rs`,
/// column stride 1), `lhs [m, k]`, `rhs [k, n]`; `parallel` lets gemm use the rayon pool.
///
/// # Safety
/// Every operand holds all the elements its strides address, and `dst` overlaps neither input.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn matmul(
    [m, n, k]: [usize; 3],
    dst: *mut f32,
    dst_rs: usize,
    accumulate: bool,
    (lhs, lhs_rs, lhs_cs): Strided,
    (rhs, rhs_rs, rhs_cs): Strided,
    parallel: bool,
) {
    let parallelism = if parallel {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: forwarded from the caller.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            dst_rs as isize,
            accumulate,
            lhs,
            lhs_cs as isize,
            lhs_rs as isize,
            rhs,
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// The im2col band of output rows `y0..y1` of one image `[C_in, H, W]` (its zero padding
/// implied, never materialised): `col` becomes `[C_in kh kw, (y1 - y0) OW]` row-major (whole
/// rows copied when the stride is 1); `col` holds exactly that many values.
pub(super) fn im2col(image: &[f32], shape: &ConvShape, y0: usize, y1: usize, col: &mut [f32]) {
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
                    for (r, phase) in phases.chunks_mut(phase_len).enumerate() {
                        for (p, &v) in phase.iter_mut().zip(row.iter().skip(r).step_by(sw)) {
                            *p = v;
                        }
                    }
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

/// `out = conv(x, weight) + bias`.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, kh, kw]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major. The caller checks that `shape.output()` is `Some`.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    if super::winograd4_enabled() && super::winograd4::applies(shape) {
        return super::winograd4::conv2d(x, weight, bias, shape);
    }
    if super::winograd_enabled() && super::winograd::applies(shape) {
        return super::winograd::conv2d(x, weight, bias, shape);
    }
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by the caller");
    let k = shape.patch();
    let spatial = oh * ow;
    let pointwise = shape.pointwise();
    let [_, _, h, w] = shape.input;
    let rows_per_tile = shape.band_rows(TILE_FLOATS);
    let tiles = oh.div_ceil(rows_per_tile);
    // Without a bias gemm overwrites the output (it never reads it): the output is left
    // unwritten until then instead of being zero-filled first.
    let read_dst = bias.is_some();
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
            .for_each_init(super::scratch::scratch, |col, task| {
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
                        false,
                    );
                }
            });
    };
    // SAFETY: the tasks cover every (image, band of output rows) and their gemms write all
    // `c_out` rows of their columns (reading them, with `read_dst`, only where the bias was
    // written first; gemm never reads the output otherwise).
    unsafe { super::scratch::written_by(batch * c_out * spatial, write) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::tests::{NETWORK_CASES, shape, values};

    /// The definition, one output at a time.
    fn reference(x: &[f32], weight: &[f32], bias: Option<&[f32]>, s: &ConvShape) -> Vec<f32> {
        let [batch, c_in, h, w] = s.input;
        let [_, c_out, oh, ow] = s.output().unwrap();
        let [kh, kw] = s.kernel;
        let mut out = vec![0.0f32; batch * c_out * oh * ow];
        for b in 0..batch {
            for co in 0..c_out {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let mut acc = bias.map_or(0.0, |b| b[co]) as f64;
                        for ci in 0..c_in {
                            for ky in 0..kh {
                                for kx in 0..kw {
                                    let iy = (oy * s.stride[0] + ky * s.dilation[0]) as isize
                                        - s.padding[0] as isize;
                                    let ix = (ox * s.stride[1] + kx * s.dilation[1]) as isize
                                        - s.padding[1] as isize;
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                        continue;
                                    }
                                    let xv =
                                        x[((b * c_in + ci) * h + iy as usize) * w + ix as usize];
                                    let wv = weight[((co * c_in + ci) * kh + ky) * kw + kx];
                                    acc += (xv * wv) as f64;
                                }
                            }
                        }
                        out[((b * c_out + co) * oh + oy) * ow + ox] = acc as f32;
                    }
                }
            }
        }
        out
    }

    #[test]
    fn matches_the_definition_for_every_geometry_the_networks_use() {
        let extra = [
            // Odd and even sizes, paddings 0..2, more channels than the tile holds rows.
            ([2, 8, 9, 11], 9, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 8, 5, 6], 12, [3, 3], [1, 1], [2, 2], [1, 1]),
            // Winograd's domain (3x3, stride 1, >= 64 channels): odd and even sizes, the
            // smallest (2x2 outputs), paddings 0..2, batch 2, many bands.
            ([1, 64, 33, 40], 32, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([2, 96, 9, 11], 16, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 128, 5, 6], 4, [3, 3], [1, 1], [2, 2], [1, 1]),
            ([1, 96, 4, 4], 8, [3, 3], [1, 1], [0, 0], [1, 1]),
            ([1, 96, 60, 7], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([2, 128, 16, 16], 64, [3, 3], [1, 1], [1, 1], [1, 1]),
            // F(4x4, 3x3) (checked directly: the dispatch leaves images of few tiles to
            // F(2x2, 3x3)): one 6x6 patch, a padded input smaller than one, sizes not a
            // multiple of 4, no padding, batch 2, many bands.
            ([1, 128, 4, 4], 5, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 64, 2, 3], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([2, 128, 9, 11], 7, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 160, 13, 7], 6, [3, 3], [1, 1], [0, 0], [1, 1]),
            ([1, 128, 70, 10], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 256, 16, 16], 20, [3, 3], [1, 1], [1, 1], [1, 1]),
            // Kernels wider or taller than the input (LPIPS's 5x5 conv on a 1x1 map, 3x3 on
            // 1xN): kernel columns that only ever read padding.
            ([1, 3, 1, 1], 4, [5, 5], [1, 1], [2, 2], [1, 1]),
            ([1, 2, 1, 3], 2, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 2, 2, 1], 3, [5, 5], [1, 1], [2, 2], [1, 1]),
            ([1, 2, 1, 2], 2, [3, 3], [2, 2], [1, 1], [1, 1]),
            ([1, 3, 3, 3], 2, [11, 11], [4, 4], [4, 4], [1, 1]),
            // 32-63 channels (im2col): ragged edges, no padding, many bands.
            ([1, 32, 10, 13], 5, [3, 3], [1, 1], [0, 0], [1, 1]),
            ([1, 40, 70, 9], 3, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([2, 32, 8, 8], 4, [3, 3], [1, 1], [1, 1], [1, 1]),
            ([1, 33, 17, 15], 6, [3, 3], [1, 1], [2, 2], [1, 1]),
        ];
        for case in NETWORK_CASES.into_iter().chain(extra) {
            let shape = shape(case);
            let (input, c_out, kernel, ..) = case;
            let x = values(input.iter().product(), 1);
            let wt = values(c_out * input[1] * kernel[0] * kernel[1], 2);
            let bias = values(c_out, 3);
            for bias in [None, Some(&bias[..])] {
                let want = reference(&x, &wt, bias, &shape);
                let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                // Both Winograd forms on every shape they compute (the dispatch below picks
                // one by channels and size).
                if super::super::winograd::fits(&shape) {
                    let got = super::super::winograd::conv2d(&x, &wt, bias, &shape);
                    let err = crate::cpu::tests::max_abs_diff(&got, &want);
                    assert!(err <= 1e-5 * scale, "F(2x2) {shape:?}: {err} ({scale})");
                }
                if super::super::winograd4::fits(&shape) {
                    let got = super::super::winograd4::conv2d(&x, &wt, bias, &shape);
                    let err = crate::cpu::tests::max_abs_diff(&got, &want);
                    assert!(err <= 4e-5 * scale, "F(4x4) {shape:?}: {err} ({scale})");
                }
                let got = conv2d(&x, &wt, bias, &shape);
                let err = crate::cpu::tests::max_abs_diff(&got, &want);
                // Relative to the largest output: the rounding grows with it (F(4x4, 3x3)'s
                // transforms round more).
                let tolerance = if super::super::winograd4::applies(&shape) {
                    4e-5
                } else {
                    1e-5
                };
                assert!(
                    err <= tolerance * scale,
                    "{shape:?}: max |diff| {err} (max |out| {scale})"
                );
            }
        }
    }

    #[test]
    fn the_cases_cover_winograd_and_im2col() {
        let shape = |c_in, kernel, stride| ConvShape {
            input: [1, c_in, 9, 9],
            c_out: 4,
            kernel,
            stride,
            padding: [1, 1],
            dilation: [1, 1],
        };
        let applies = |s| super::super::winograd::fits(&s);
        assert!(applies(shape(
            super::super::winograd::MIN_CHANNELS,
            [3, 3],
            [1, 1]
        )));
        assert!(!applies(shape(
            super::super::winograd::MIN_CHANNELS - 1,
            [3, 3],
            [1, 1]
        )));
        assert!(!applies(shape(128, [3, 3], [2, 2])));
        assert!(!applies(shape(128, [5, 5], [1, 1])));
        let four = |s| super::super::winograd4::applies(&s);
        // F(4x4, 3x3) from 64 channels on images of at least 128 tiles of 4x4 (over the batch).
        let large = |c_in, kernel, stride| ConvShape {
            input: [1, c_in, 48, 48],
            ..shape(c_in, kernel, stride)
        };
        assert!(four(large(
            super::super::winograd4::MIN_CHANNELS,
            [3, 3],
            [1, 1]
        )));
        assert!(!four(large(
            super::super::winograd4::MIN_CHANNELS - 1,
            [3, 3],
            [1, 1]
        )));
        assert!(!four(large(128, [3, 3], [2, 2])));
        // 32x32 is 64 tiles: F(2x2, 3x3), unless the batch makes it 128.
        let batch = |b| ConvShape {
            input: [b, 128, 32, 32],
            ..shape(128, [3, 3], [1, 1])
        };
        assert!(!four(batch(1)) && applies(batch(1)) && four(batch(2)));
        // F(2x2, 3x3) from 256 tiles of 2x2: im2col below (32x32 is 256, 30x30 225).
        let two = |s| super::super::winograd::applies(&s);
        let side = |n| ConvShape {
            input: [1, 128, n, n],
            ..shape(128, [3, 3], [1, 1])
        };
        assert!(two(side(32)) && !two(side(30)) && !two(shape(128, [3, 3], [1, 1])));
        // The kernels themselves take any size, down to a padded input smaller than a patch.
        let tiny = ConvShape {
            input: [1, 128, 3, 3],
            ..shape(128, [3, 3], [1, 1])
        };
        assert!(super::super::winograd4::fits(&tiny) && !four(tiny) && applies(tiny) && !two(tiny));
    }

    #[test]
    fn a_kernel_larger_than_the_padded_input_has_no_output() {
        let shape = ConvShape {
            input: [1, 1, 2, 2],
            c_out: 1,
            kernel: [5, 5],
            stride: [1, 1],
            padding: [1, 1],
            dilation: [1, 1],
        };
        assert!(shape.output().is_none());
    }
}
