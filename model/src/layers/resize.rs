//! Resizing to an arbitrary size as PyTorch's `F.interpolate` without antialiasing:
//! bilinear with `align_corners = False` and the legacy `nearest` (`src = floor(dst * in / out)`).
//! Written with index selections and weighted sums, so it differentiates on every backend.

use burn::prelude::*;
use burn::tensor::Int;

/// Bilinear resize to `[height, width]`, `align_corners = False`, borders clamped.
///
/// # Shapes
/// `[batch, C, H, W] -> [batch, C, height, width]`
pub fn resize_bilinear(x: Tensor<4>, [height, width]: [usize; 2]) -> Tensor<4> {
    let x = resize_axis_bilinear(x, 3, width);
    resize_axis_bilinear(x, 2, height)
}

/// Nearest resize to `[height, width]` (PyTorch's default `nearest`).
pub fn resize_nearest(x: Tensor<4>, [height, width]: [usize; 2]) -> Tensor<4> {
    let device = x.device();
    let [_, _, h, w] = x.dims();
    let pick = |n_in: usize, n_out: usize| -> Tensor<1, Int> {
        let idx: Vec<i64> = (0..n_out)
            .map(|d| ((d * n_in) / n_out).min(n_in - 1) as i64)
            .collect();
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
