//! Resizing to an arbitrary size as PyTorch's `F.interpolate` (no antialiasing), written as one
//! small matrix product per axis so it runs and differentiates on every backend: bilinear with
//! `align_corners = True` or `False`, and bicubic (`a = -0.75`, taps clamped at the border,
//! `align_corners = False`), the modes the depth network uses. On the plain flex device the same
//! matrices run by their nonzero taps ([`crate::cpu::resize_by`]).

use burn::prelude::*;

use crate::tensor_from_vec;

/// An interpolation rule along one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// Linear; `align_corners = true` maps the end samples onto each other.
    Bilinear {
        /// PyTorch's `align_corners`.
        align_corners: bool,
    },
    /// Cubic convolution with `a = -0.75`, `align_corners = False` (PyTorch's `bicubic`).
    Bicubic,
}

/// Resizes dims 2 and 3 of `x` to `[height, width]` by `mode` (width first; every rule is the
/// identity on an axis whose size does not change).
///
/// # Shapes
/// `[B, C, H, W] -> [B, C, height, width]`
pub fn interpolate(x: Tensor<4>, [height, width]: [usize; 2], mode: Interpolation) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    if h != height || w != width {
        let (rows, cols) = (weights(h, height, mode), weights(w, width, mode));
        if let Some(y) = crate::cpu::resize_by(&x, &rows, &cols) {
            return y;
        }
    }
    let device = x.device();
    let x = if w == width {
        x
    } else {
        let m = tensor_from_vec(weights(w, width, mode), [width, w], &device);
        x.reshape([b * c * h, w])
            .matmul(m.transpose())
            .reshape([b, c, h, width])
    };
    if h == height {
        return x;
    }
    let m = tensor_from_vec(weights(h, height, mode), [height, h], &device);
    x.swap_dims(2, 3)
        .reshape([b * c * width, h])
        .matmul(m.transpose())
        .reshape([b, c, width, height])
        .swap_dims(2, 3)
}

/// The `[n_out, n_in]` matrix (row-major) that resizes one axis by `mode`.
pub fn weights(n_in: usize, n_out: usize, mode: Interpolation) -> Vec<f32> {
    let mut m = vec![0f32; n_out * n_in];
    let scale = n_in as f64 / n_out as f64;
    let last = n_in as i64 - 1;
    for d in 0..n_out {
        let row = &mut m[d * n_in..(d + 1) * n_in];
        match mode {
            Interpolation::Bilinear { align_corners } => {
                let src = if align_corners {
                    if n_out > 1 {
                        d as f64 * (n_in as f64 - 1.0) / (n_out as f64 - 1.0)
                    } else {
                        0.0
                    }
                } else {
                    ((d as f64 + 0.5) * scale - 0.5).max(0.0)
                };
                let i0 = (src.floor() as i64).min(last);
                let i1 = (i0 + 1).min(last);
                let t = (src - i0 as f64) as f32;
                row[i0 as usize] += 1.0 - t;
                row[i1 as usize] += t;
            }
            Interpolation::Bicubic => {
                let src = (d as f64 + 0.5) * scale - 0.5;
                let i0 = src.floor();
                let t = src - i0;
                for (k, wk) in cubic_weights(t, -0.75).into_iter().enumerate() {
                    let i = (i0 as i64 - 1 + k as i64).clamp(0, last) as usize;
                    row[i] += wk as f32;
                }
            }
        }
    }
    m
}

/// Keys' cubic convolution weights of the taps at `-1, 0, 1, 2` for a fraction `t` in [0, 1).
pub(crate) fn cubic_weights(t: f64, a: f64) -> [f64; 4] {
    let near = |x: f64| ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0;
    let far = |x: f64| ((a * x - 5.0 * a) * x + 8.0 * a) * x - 4.0 * a;
    [far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_sum_to_one() {
        for mode in [
            Interpolation::Bilinear {
                align_corners: true,
            },
            Interpolation::Bilinear {
                align_corners: false,
            },
            Interpolation::Bicubic,
        ] {
            for (a, b) in [(5, 9), (9, 5), (37, 13), (1, 4), (4, 1)] {
                let m = weights(a, b, mode);
                for row in m.chunks(a) {
                    let s: f32 = row.iter().sum();
                    assert!((s - 1.0).abs() < 1e-5, "{mode:?} {a}->{b}: {s}");
                }
            }
        }
    }

    #[test]
    fn align_corners_keeps_the_ends_and_same_size_is_identity() {
        let m = weights(
            4,
            7,
            Interpolation::Bilinear {
                align_corners: true,
            },
        );
        assert_eq!(&m[0..4], &[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(&m[24..28], &[0.0, 0.0, 0.0, 1.0]);
        let id = weights(6, 6, Interpolation::Bicubic);
        for (i, row) in id.chunks(6).enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - f32::from(u8::from(i == j))).abs() < 1e-7);
            }
        }
    }
}
