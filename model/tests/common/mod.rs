//! Helpers shared by the parity tests (CPU and wgpu).

use std::path::Path;

use burn::prelude::*;
use model::tensor_from_vec;

/// A `[N, C, H, W]` float32 `.npy` fixture as a tensor on `device`.
pub fn fixture_tensor(dir: &Path, name: &str, device: &Device) -> Tensor<4> {
    let arr = sim::npy::read_npy(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
    let shape: [usize; 4] = arr
        .shape
        .clone()
        .try_into()
        .unwrap_or_else(|_| panic!("{name}: shape {:?}", arr.shape));
    tensor_from_vec(arr.data, shape, device)
}

/// A motion field as `[1, 2, H, W]`.
pub fn field_tensor(m: &sim::MotionField, device: &Device) -> Tensor<4> {
    tensor_from_vec(
        m.as_planar().to_vec(),
        [1, 2, m.height(), m.width()],
        device,
    )
}

/// `max |a - b|` over two value lists of the same length.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max)
}
