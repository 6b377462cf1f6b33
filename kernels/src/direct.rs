//! Direct convolution for layers of very few output channels (RAFT's flow head, 256 -> 2; the
//! motion translator's last layer, 64 -> 2): each block of 32 outputs of a row is the sum over
//! input channels and kernel taps of shifted input rows, its accumulators held in registers
//! for two or [`MAX_OUT`] channels at once. Winograd's forms pay a transform of every input
//! channel for a gemm only a few rows tall there, and im2col a copy `kh kw` times the input.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::gemm::SharedMut;
use crate::padding::PaddedImage;
use crate::scratch;
use crate::shape::ConvShape;

/// Most output channels this algorithm takes.
pub const MAX_OUT: usize = 4;

/// Outputs of a row computed together: two AVX-512 registers per channel, so that each tap's
/// multiply-adds form at least four independent chains (one block of 16 with four channels,
/// latency-bound, ran at half the rate of two).
const LANES: usize = 32;

/// Whether [`conv2d`] takes `shape`: stride 1, no dilation, at most [`MAX_OUT`] outputs.
pub fn applies(shape: &ConvShape) -> bool {
    shape.c_out <= MAX_OUT
        && shape.stride == [1, 1]
        && shape.dilation == [1, 1]
        && shape.output().is_some()
}

/// `out = conv(x, weight) + bias` for a convolution that [`applies`].
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in, kh, kw]`, `bias [C_out]`, all row-major;
/// returns `[B, C_out, OH, OW]` row-major.
pub fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, shape: &ConvShape) -> Vec<f32> {
    assert!(applies(shape), "direct convolution of {shape:?}");
    let [batch, c_in, _, _] = shape.input;
    let [_, c_out, oh, ow] = shape.output().expect("checked by applies");
    let [kh, kw] = shape.kernel;
    // Channels computed together: 2 or 4 (a layer of one or three pads with zero weights).
    let group = if c_out <= 2 { 2 } else { MAX_OUT };
    // Each task's band: the `kh` padded input rows of its output row in every channel, each
    // long enough for every block's loads at every tap (about 200 KB at 256 channels of 56).
    let wp = ow.div_ceil(LANES) * LANES + kw - 1;
    // `[C_in, kh, kw, group]`: the outputs' weights of one tap side by side, zero past C_out.
    let taps = c_in * kh * kw;
    let mut packed = vec![0.0f32; taps * group];
    for co in 0..c_out {
        for t in 0..taps {
            packed[t * group + co] = weight[co * taps + t];
        }
    }
    let mut init = [0.0f32; MAX_OUT];
    if let Some(bias) = bias {
        init[..c_out].copy_from_slice(&bias[..c_out]);
    }
    let geometry = Geometry { c_in, wp, kh, kw };
    let write = |out: &mut [MaybeUninit<f32>]| {
        let dst = SharedMut(out.as_mut_ptr().cast::<f32>());
        (0..batch * oh)
            .into_par_iter()
            .for_each_init(scratch::scratch, |band, task| {
                let (b, oy) = (task / oh, task % oh);
                let image = PaddedImage::of(x, shape, b);
                let band = band.get(c_in * kh * wp);
                for (i, row) in band.chunks_exact_mut(wp).enumerate() {
                    let (c, ky) = (i / kh, i % kh);
                    image.copy_row(c, oy + ky, row);
                }
                let mut rows = [0.0f32; MAX_OUT * LANES];
                for x0 in (0..ow).step_by(LANES) {
                    block(band, &geometry, x0, group, &packed, &init, &mut rows);
                    let n = LANES.min(ow - x0);
                    for (co, values) in rows.chunks_exact(LANES).take(c_out).enumerate() {
                        // SAFETY: row `oy` of channel `co` of image `b` is this task's alone, and
                        // `x0 + n <= ow` keeps the copy inside it.
                        unsafe {
                            let at = dst.get().add(((b * c_out + co) * oh + oy) * ow + x0);
                            std::ptr::copy_nonoverlapping(values.as_ptr(), at, n);
                        }
                    }
                }
            });
    };
    // SAFETY: the tasks cover every (image, output row), and each writes that row of every
    // output channel in full.
    unsafe { scratch::written_by(batch * c_out * oh * ow, write) }
}

/// The band's and the kernel's sizes.
struct Geometry {
    c_in: usize,
    wp: usize,
    kh: usize,
    kw: usize,
}

/// Outputs `x0 .. x0 + LANES` of one output row of `N` channels, into the first `N` rows of
/// `rows [MAX_OUT, LANES]`, from its band `[C_in, kh, wp]` of padded input rows and `packed
/// [C_in, kh, kw, N]`, starting from `init` (the bias).
#[inline(always)]
fn block_of<const N: usize>(
    band: &[f32],
    g: &Geometry,
    x0: usize,
    packed: &[f32],
    init: &[f32; MAX_OUT],
    rows: &mut [f32; MAX_OUT * LANES],
) {
    let mut acc = [[0.0f32; LANES]; N];
    for (a, &v) in acc.iter_mut().zip(init) {
        *a = [v; LANES];
    }
    for c in 0..g.c_in {
        for ky in 0..g.kh {
            let row = &band[(c * g.kh + ky) * g.wp + x0..][..LANES + g.kw - 1];
            let weights = &packed[(c * g.kh + ky) * g.kw * N..][..g.kw * N];
            for (kx, wt) in weights.chunks_exact(N).enumerate() {
                let src: &[f32; LANES] = row[kx..kx + LANES].try_into().expect("LANES");
                for (a, &wv) in acc.iter_mut().zip(wt) {
                    for (s, &v) in a.iter_mut().zip(src) {
                        *s = wv.mul_add(v, *s);
                    }
                }
            }
        }
    }
    for (dst, a) in rows.chunks_exact_mut(LANES).zip(&acc) {
        dst.copy_from_slice(a);
    }
}

widest! {
    /// [`block_of`] for `group` (2 or [`MAX_OUT`]) channels.
    fn block(
        band: &[f32],
        g: &Geometry,
        x0: usize,
        group: usize,
        packed: &[f32],
        init: &[f32; MAX_OUT],
        rows: &mut [f32; MAX_OUT * LANES],
    ) {
        if group == 2 {
            block_of::<2>(band, g, x0, packed, init, rows)
        } else {
            block_of::<MAX_OUT>(band, g, x0, packed, init, rows)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::values;

    #[test]
    fn the_direct_sum_is_the_convolution() {
        for (c_in, c_out, [h, w], [kh, kw], [ph, pw], batch) in [
            (5, 2, [7, 19], [3, 3], [1, 1], 2),
            (3, 4, [5, 33], [3, 5], [1, 2], 1),
            (2, 1, [4, 4], [1, 1], [0, 0], 1),
            (6, 3, [6, 17], [7, 7], [3, 3], 1),
        ] {
            let shape = ConvShape {
                input: [batch, c_in, h, w],
                c_out,
                kernel: [kh, kw],
                stride: [1, 1],
                padding: [ph, pw],
                dilation: [1, 1],
            };
            let x = values(batch * c_in * h * w, 1);
            let wt = values(c_out * c_in * kh * kw, 2);
            let bias = values(c_out, 3);
            let got = conv2d(&x, &wt, Some(&bias), &shape);
            let [_, _, oh, ow] = shape.output().unwrap();
            for b in 0..batch {
                for co in 0..c_out {
                    for oy in 0..oh {
                        for ox in 0..ow {
                            let mut want = bias[co] as f64;
                            for c in 0..c_in {
                                for ky in 0..kh {
                                    for kx in 0..kw {
                                        let (iy, ix) = (oy + ky, ox + kx);
                                        if iy < ph || ix < pw || iy - ph >= h || ix - pw >= w {
                                            continue;
                                        }
                                        let xv = x[((b * c_in + c) * h + iy - ph) * w + ix - pw];
                                        let wv = wt[((co * c_in + c) * kh + ky) * kw + kx];
                                        want += xv as f64 * wv as f64;
                                    }
                                }
                            }
                            let v = got[((b * c_out + co) * oh + oy) * ow + ox] as f64;
                            assert!((v - want).abs() < 1e-5, "{shape:?} {co} {oy} {ox}");
                        }
                    }
                }
            }
        }
    }
}
