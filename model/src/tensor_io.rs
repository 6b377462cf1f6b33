//! Moving data between Rust vectors and Burn tensors.

use burn::prelude::*;
use burn::tensor::TensorData;

/// A float tensor of `shape` from row-major `data` on `device`.
///
/// # Panics
/// When `data.len()` is not the product of `shape` (a programmer error).
pub fn tensor_from_vec<const D: usize>(
    data: Vec<f32>,
    shape: [usize; D],
    device: &Device,
) -> Tensor<D> {
    assert_eq!(
        data.len(),
        shape.iter().product::<usize>(),
        "data length does not match shape {shape:?}"
    );
    Tensor::from_data(TensorData::new(data, shape), device)
}

/// The values of a float tensor, row-major, as f32.
pub fn tensor_to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("a float tensor converts to f32")
}
