//! Max and average pooling on the CPU as two separable passes per channel plane: a
//! horizontal pass over every input row, then a vertical pass over whole rows (unit stride,
//! vectorised). Burn's flex pooling gathers every window element by index and was a sixth of an
//! LPIPS pair.

use rayon::prelude::*;

/// What a pooling window computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoolKind {
    /// The maximum (NaN when the window holds one, as PyTorch); padding counts as minus
    /// infinity (never chosen).
    Max,
    /// The mean with padding counted as zeros (`count_include_pad = True`): the window sum over
    /// `k * k`.
    Avg,
}

/// The geometry of a square pooling: kernel, stride, zero padding on each side.
#[derive(Clone, Copy, Debug)]
pub struct PoolShape {
    /// Input `[B, C, H, W]`.
    pub input: [usize; 4],
    /// Window side.
    pub kernel: usize,
    /// Step between windows.
    pub stride: usize,
    /// Padding on each side (at most half the kernel, as PyTorch requires).
    pub padding: usize,
}

impl PoolShape {
    /// `[B, C, OH, OW]` (floor mode), or `None` when the window does not fit or the padding is
    /// more than half the kernel.
    pub fn output(&self) -> Option<[usize; 4]> {
        let [b, c, h, w] = self.input;
        let (k, s, p) = (self.kernel, self.stride, self.padding);
        let size = |n: usize| (n + 2 * p >= k).then(|| (n + 2 * p - k) / s + 1);
        (k > 0 && s > 0 && 2 * p <= k).then_some(())?;
        Some([b, c, size(h)?, size(w)?])
    }
}

/// The pooled planes `[B, C, OH, OW]` of `x [B, C, H, W]` (row-major); the caller checks that
/// `shape.output()` is `Some`.
pub fn pool2d(x: &[f32], shape: &PoolShape, kind: PoolKind) -> Vec<f32> {
    let area = (shape.kernel * shape.kernel) as f32;
    // One monomorphised copy per kind, so the row loops vectorise.
    match kind {
        // A NaN in the window wins, as in PyTorch (`f32::max` would skip it).
        PoolKind::Max => separable(x, shape, f32::NEG_INFINITY, nan_max, 1.0),
        PoolKind::Avg => separable(x, shape, 0.0, |a, b| a + b, 1.0 / area),
    }
}

/// The larger of two values, or NaN when `b` is (once NaN, it stays).
#[inline(always)]
fn nan_max(a: f32, b: f32) -> f32 {
    if b > a || b.is_nan() { b } else { a }
}

/// Both passes with `combine` starting from `fill`, the result multiplied by `scale`.
fn separable(
    x: &[f32],
    shape: &PoolShape,
    fill: f32,
    combine: impl Fn(f32, f32) -> f32 + Copy + Sync,
    scale: f32,
) -> Vec<f32> {
    let [_, _, h, w] = shape.input;
    let [_, _, oh, ow] = shape.output().expect("checked by the caller");
    let (k, s, p) = (shape.kernel, shape.stride, shape.padding);
    // The input rows or columns `i s - p ..+ k` clipped to `0..n`.
    let window = move |i: usize, n: usize| {
        let start = (i * s) as isize - p as isize;
        (start.max(0) as usize)..((start + k as isize) as usize).min(n)
    };
    let mut out = crate::scratch::zeroed(x.len() / (h * w) * oh * ow);
    out.par_chunks_mut(oh * ow)
        .zip(x.par_chunks(h * w))
        .for_each_init(crate::scratch::scratch, |rows, (dst, plane)| {
            // Horizontal pass: `rows[y][ox]` combines the window of output column ox in row y
            // (every value is written).
            let rows = rows.get(h * ow);
            for (y, row) in rows.chunks_mut(ow).enumerate() {
                let src = &plane[y * w..(y + 1) * w];
                for (ox, v) in row.iter_mut().enumerate() {
                    *v = src[window(ox, w)].iter().fold(fill, |a, &b| combine(a, b));
                }
            }
            // Vertical pass over whole rows.
            for (oy, out_row) in dst.chunks_mut(ow).enumerate() {
                out_row.fill(fill);
                for y in window(oy, h) {
                    for (o, &v) in out_row.iter_mut().zip(&rows[y * ow..(y + 1) * ow]) {
                        *o = combine(*o, v);
                    }
                }
                if scale != 1.0 {
                    out_row.iter_mut().for_each(|o| *o *= scale);
                }
            }
        });
    out
}

/// The gradient of [`PoolKind::Avg`] pooling with respect to its input: every output
/// gradient spread over its window (`1 / k^2` each), as the two passes' adjoints (vertical,
/// then horizontal).
///
/// # Shapes
/// `grad [B, C, OH, OW]` -> `[B, C, H, W]`, row-major.
pub fn avg_pool2d_backward(grad: &[f32], shape: &PoolShape) -> Vec<f32> {
    let [b, c, h, w] = shape.input;
    let [_, _, oh, ow] = shape.output().expect("checked by the caller");
    let (k, s, p) = (shape.kernel, shape.stride, shape.padding);
    let scale = 1.0 / (k * k) as f32;
    let window = move |i: usize, n: usize| {
        let start = (i * s) as isize - p as isize;
        (start.max(0) as usize)..((start + k as isize) as usize).min(n)
    };
    let mut gx = crate::scratch::zeroed(b * c * h * w);
    gx.par_chunks_mut(h * w)
        .zip(grad.par_chunks(oh * ow))
        .for_each_init(crate::scratch::scratch, |rows, (dst, g)| {
            // Vertical adjoint: `rows[y]` sums the gradient rows whose windows cover row y.
            let rows = rows.get(h * ow);
            rows.fill(0.0);
            for (oy, g_row) in g.chunks_exact(ow).enumerate() {
                for y in window(oy, h) {
                    for (r, &v) in rows[y * ow..(y + 1) * ow].iter_mut().zip(g_row) {
                        *r += v;
                    }
                }
            }
            // Horizontal adjoint.
            for (row, out) in rows.chunks_exact(ow).zip(dst.chunks_exact_mut(w)) {
                for (ox, &v) in row.iter().enumerate() {
                    let v = v * scale;
                    out[window(ox, w)].iter_mut().for_each(|o| *o += v);
                }
            }
        });
    gx
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{max_abs_diff, values};

    /// The definition: every window element by index.
    fn reference(x: &[f32], shape: &PoolShape, kind: PoolKind) -> Vec<f32> {
        let [b, c, h, w] = shape.input;
        let [_, _, oh, ow] = shape.output().unwrap();
        let (k, s, p) = (shape.kernel, shape.stride, shape.padding);
        let mut out = Vec::new();
        for plane in 0..b * c {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = match kind {
                        PoolKind::Max => f32::NEG_INFINITY,
                        PoolKind::Avg => 0.0,
                    };
                    for ky in 0..k {
                        for kx in 0..k {
                            let (iy, ix) = (
                                (oy * s + ky) as isize - p as isize,
                                (ox * s + kx) as isize - p as isize,
                            );
                            if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                continue;
                            }
                            let v = x[(plane * h + iy as usize) * w + ix as usize];
                            acc = match kind {
                                PoolKind::Max => acc.max(v),
                                PoolKind::Avg => acc + v,
                            };
                        }
                    }
                    out.push(match kind {
                        PoolKind::Max => acc,
                        PoolKind::Avg => acc / (k * k) as f32,
                    });
                }
            }
        }
        out
    }

    #[test]
    fn matches_the_definition() {
        // LPIPS (3/2/0), the encoder's pools (3/2/1), VGG (2/2/0), odd and even sizes, a plane
        // smaller than the kernel plus padding.
        for (input, kernel, stride, padding) in [
            ([2, 3, 95, 127], 3, 2, 0),
            ([1, 4, 16, 17], 3, 2, 1),
            ([1, 2, 9, 8], 3, 2, 1),
            ([2, 3, 12, 10], 2, 2, 0),
            ([1, 1, 2, 3], 3, 2, 1),
            ([1, 2, 7, 7], 5, 1, 2),
        ] {
            let shape = PoolShape {
                input,
                kernel,
                stride,
                padding,
            };
            let x = values(input.iter().product(), 4);
            for kind in [PoolKind::Max, PoolKind::Avg] {
                let err = max_abs_diff(&pool2d(&x, &shape, kind), &reference(&x, &shape, kind));
                assert!(err < 1e-6, "{shape:?} {kind:?}: {err}");
            }
        }
    }

    #[test]
    fn a_nan_in_the_window_gives_nan_as_in_pytorch() {
        let shape = PoolShape {
            input: [1, 1, 5, 5],
            kernel: 3,
            stride: 2,
            padding: 0,
        };
        let mut x = values(25, 1);
        x[0] = f32::NAN;
        let out = pool2d(&x, &shape, PoolKind::Max);
        assert!(out[0].is_nan());
        assert!(out[1..].iter().all(|v| v.is_finite()));
    }

    #[test]
    fn too_much_padding_or_too_small_an_input_has_no_output() {
        let shape = |input, padding| PoolShape {
            input,
            kernel: 3,
            stride: 2,
            padding,
        };
        assert!(shape([1, 1, 1, 1], 0).output().is_none());
        assert!(shape([1, 1, 8, 8], 2).output().is_none());
        assert_eq!(shape([1, 1, 1, 1], 1).output(), Some([1, 1, 1, 1]));
    }
}
