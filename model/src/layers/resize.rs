//! Resizing to an arbitrary size as PyTorch's `F.interpolate` without antialiasing:
//! bilinear with `align_corners = False` and the legacy `nearest` (`src = floor(dst * in / out)`).
//! Written with index selections and weighted sums, so it differentiates on every backend; on
//! the plain flex device both run natively by their one-axis taps ([`crate::cpu::resize_by`]).

use burn::prelude::*;
use burn::tensor::Int;

use super::interpolate::{Interpolation, weights};

/// Bilinear resize to `[height, width]`, `align_corners = False`, borders clamped.
///
/// # Shapes
/// `[batch, C, H, W] -> [batch, C, height, width]`
pub fn resize_bilinear(x: Tensor<4>, [height, width]: [usize; 2]) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    let mode = Interpolation::Bilinear {
        align_corners: false,
    };
    let (rows, cols) = (weights(h, height, mode), weights(w, width, mode));
    match crate::cpu::resize_by(&x, &rows, &cols) {
        Some(y) => y,
        None => bilinear_by_selection(x, [height, width]),
    }
}

/// [`resize_bilinear`] on Burn's operators.
fn bilinear_by_selection(x: Tensor<4>, [height, width]: [usize; 2]) -> Tensor<4> {
    let x = resize_axis_bilinear(x, 3, width);
    resize_axis_bilinear(x, 2, height)
}

/// Nearest resize to `[height, width]` (PyTorch's default `nearest`).
pub fn resize_nearest(x: Tensor<4>, [height, width]: [usize; 2]) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    if h > 0 && w > 0 {
        // One 1 per row: the native taps copy the picked values exactly.
        let dense = |n_in: usize, n_out: usize| {
            let mut m = vec![0f32; n_out * n_in];
            for d in 0..n_out {
                m[d * n_in + source(d, n_in, n_out)] = 1.0;
            }
            m
        };
        if let Some(y) = crate::cpu::resize_by(&x, &dense(h, height), &dense(w, width)) {
            return y;
        }
    }
    nearest_by_selection(x, [height, width])
}

/// The input index of output index `d` of a nearest resize from `n_in` to `n_out`.
fn source(d: usize, n_in: usize, n_out: usize) -> usize {
    ((d * n_in) / n_out).min(n_in - 1)
}

/// [`resize_nearest`] on Burn's operators.
fn nearest_by_selection(x: Tensor<4>, [height, width]: [usize; 2]) -> Tensor<4> {
    let device = x.device();
    let [_, _, h, w] = x.dims();
    let pick = |n_in: usize, n_out: usize| -> Tensor<1, Int> {
        let idx: Vec<i64> = (0..n_out).map(|d| source(d, n_in, n_out) as i64).collect();
        Tensor::from_data(burn::tensor::TensorData::new(idx, [n_out]), &device)
    };
    let x = if w == width {
        x
    } else {
        x.select(3, pick(w, width))
    };
    if h == height {
        x
    } else {
        x.select(2, pick(h, height))
    }
}

fn resize_axis_bilinear(x: Tensor<4>, dim: usize, n_out: usize) -> Tensor<4> {
    let n_in = x.dims()[dim];
    if n_in == n_out {
        return x;
    }
    let device = x.device();
    let scale = n_in as f64 / n_out as f64;
    let (mut i0, mut i1, mut w1) = (
        Vec::with_capacity(n_out),
        Vec::with_capacity(n_out),
        Vec::with_capacity(n_out),
    );
    for d in 0..n_out {
        let src = ((d as f64 + 0.5) * scale - 0.5).max(0.0);
        let a = (src.floor() as usize).min(n_in - 1);
        let b = (a + 1).min(n_in - 1);
        i0.push(a as i64);
        i1.push(b as i64);
        w1.push((src - a as f64) as f32);
    }
    let index = |v: Vec<i64>| {
        Tensor::<1, Int>::from_data(burn::tensor::TensorData::new(v, [n_out]), &device)
    };
    let mut shape = [1usize; 4];
    shape[dim] = n_out;
    let w1 =
        Tensor::<1>::from_data(burn::tensor::TensorData::new(w1, [n_out]), &device).reshape(shape);
    let w0 = w1.clone().neg() + 1.0;
    x.clone().select(dim, index(i0)) * w0 + x.select(dim, index(i1)) * w1
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn the_native_resizes_equal_the_selections() {
        let device = Device::flex();
        for ([h, w], size) in [
            ([256, 256], [128, 128]),
            ([9, 13], [4, 27]),
            ([5, 7], [5, 3]),
            ([1, 6], [3, 1]),
        ] {
            let x = Tensor::<4>::random([2, 3, h, w], Distribution::Default, &device);
            assert!(crate::cpu::native(&x));
            let diff = |a: Tensor<4>, b: Tensor<4>| {
                assert_eq!(a.dims(), b.dims());
                let (a, b) = (
                    a.into_data().try_to_vec::<f32>(),
                    b.into_data().try_to_vec::<f32>(),
                );
                let (a, b) = (a.unwrap(), b.unwrap());
                a.iter()
                    .zip(&b)
                    .map(|(p, q)| (p - q).abs())
                    .fold(0f32, f32::max)
            };
            let bilinear = diff(
                resize_bilinear(x.clone(), size),
                bilinear_by_selection(x.clone(), size),
            );
            assert!(bilinear < 1e-6, "{h}x{w} -> {size:?}: {bilinear}");
            let nearest = diff(
                resize_nearest(x.clone(), size),
                nearest_by_selection(x, size),
            );
            assert_eq!(nearest, 0.0, "{h}x{w} -> {size:?}");
        }
    }
}
