//! What the kernels' tests share: deterministic values, the geometries the networks use, and
//! a NaN-aware difference.

use crate::shape::ConvShape;

/// `n` deterministic values in [-1, 1) (a different sequence per `seed`).
pub fn values(n: usize, seed: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (((i * 7919 + seed * 104729) % 2003) as f32 / 1001.5) - 1.0)
        .collect()
}

/// `(input, c_out, kernel, stride, padding, dilation)` of a test convolution.
pub type Case = (
    [usize; 4],
    usize,
    [usize; 2],
    [usize; 2],
    [usize; 2],
    [usize; 2],
);

/// Geometries the networks use, for the kernels' tests against the definition: 3x3/p1,
/// 11x11/s4/p2 (AlexNet), 5x5/p2, 1x1, 4x4/s2 (the discriminator), a non-square strided
/// dilated kernel, a tall image, no padding.
pub const NETWORK_CASES: [Case; 8] = [
    ([2, 5, 9, 11], 7, [3, 3], [1, 1], [1, 1], [1, 1]),
    ([1, 3, 23, 19], 4, [11, 11], [4, 4], [2, 2], [1, 1]),
    ([1, 4, 12, 12], 6, [5, 5], [1, 1], [2, 2], [1, 1]),
    ([2, 6, 8, 10], 3, [1, 1], [1, 1], [0, 0], [1, 1]),
    ([1, 3, 16, 16], 5, [4, 4], [2, 2], [1, 1], [1, 1]),
    ([1, 2, 10, 9], 3, [3, 2], [2, 1], [0, 1], [2, 1]),
    ([1, 8, 300, 7], 2, [3, 3], [1, 1], [1, 1], [1, 1]),
    ([1, 16, 12, 7], 8, [3, 3], [1, 1], [0, 0], [1, 1]),
];

/// The geometry of a [`Case`].
pub fn shape((input, c_out, kernel, stride, padding, dilation): Case) -> ConvShape {
    ConvShape {
        input,
        c_out,
        kernel,
        stride,
        padding,
        dilation,
    }
}

/// `max |a - b|` over two value lists of the same length; NaN if any difference is NaN
/// (`f32::max` would drop it), so that a NaN fails every `err <= tolerance` check.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m })
}
