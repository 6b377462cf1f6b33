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

/// `erf(x)` in f64 to about 1e-10 for the tests: its Maclaurin series up to |x| = 3, the
/// asymptotic series of `erfc` above (whose error there is below 1e-5 of `erfc`, under 1e-9).
pub fn erf_f64(x: f64) -> f64 {
    if x.abs() > 3.0 {
        let a = x.abs();
        let c = (-a * a).exp() / (a * std::f64::consts::PI.sqrt())
            * (1.0 - 1.0 / (2.0 * a * a) + 3.0 / (4.0 * a.powi(4)));
        return (1.0 - c).copysign(x);
    }
    let (mut term, mut sum) = (x, x);
    for n in 1..200 {
        term *= -x * x / n as f64;
        sum += term / (2 * n + 1) as f64;
    }
    sum * 2.0 / std::f64::consts::PI.sqrt()
}
