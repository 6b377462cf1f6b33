//! Helpers shared by the parity, training and wgpu tests (each test binary uses some of them).
#![allow(dead_code)]

use std::path::Path;

use burn::prelude::*;
use model::{Triplet, tensor_from_vec};

/// A `[N, C, H, W]` float32 `.npy` fixture as a tensor on `device`.
pub fn fixture_tensor(dir: &Path, name: &str, device: &Device) -> Tensor<4> {
    let arr = formats::npy::read_npy(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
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

/// `max |a - b|` over two value lists of the same length (NaN if any difference is NaN).
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m })
}

/// A `.npy` fixture as it is stored.
pub fn npy(dir: &Path, name: &str) -> formats::npy::NpyArray {
    formats::npy::read_npy(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// `max |a - b| / max |b|`: the error as a share of the reference's largest value.
pub fn rel(a: &[f32], b: &[f32]) -> f32 {
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs()));
    max_abs_diff(a, b) / scale
}

/// A training triplet of two `[2, 3, w, w]` images in [-1, 1] and two displacement fields
/// (pixels) with frame indices, the same on every device.
pub fn triplet(device: &Device, w: usize) -> Triplet {
    let img = |seed: usize| {
        tensor_from_vec(
            (0..2 * 3 * w * w)
                .map(|i| (((i + seed) * 7919 % 997) as f32 / 498.5) - 1.0)
                .collect(),
            [2, 3, w, w],
            device,
        )
    };
    let disp = |s: f32| {
        tensor_from_vec(
            (0..2 * 2 * w * w)
                .map(|i| s * ((i % 7) as f32 - 3.0) / 3.0)
                .collect(),
            [2, 2, w, w],
            device,
        )
    };
    Triplet {
        start: img(1),
        end: img(2),
        disp_fwd: disp(1.3),
        disp_bwd: disp(-0.7),
        index: vec![[0, 3, 9], [2, 5, 6]],
    }
}
