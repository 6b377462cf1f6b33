//! Native CPU kernels for inference on the flex device, where the networks spend their time:
//! the convolution and the softmax splat. Each public function here takes and returns Burn
//! tensors and runs the native kernel only on a flex device without autodiff (f32); anywhere
//! else (autodiff for training, wgpu) it is Burn's own operator, so results and gradients are
//! the same on every backend. `SLR_CPU_KERNELS=burn` in the environment turns the native
//! kernels off (to compare, or to rule them out).

mod conv;
mod splat;

use burn::prelude::*;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{DType, TensorData};

pub use conv::ConvShape;

/// Whether `t` lives on the plain flex device as f32 (the native kernels' domain) and the
/// native kernels are on.
pub fn native<const D: usize>(t: &Tensor<D>) -> bool {
    static ENABLED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let enabled =
        *ENABLED.get_or_init(|| std::env::var("SLR_CPU_KERNELS").as_deref() != Ok("burn"));
    enabled && t.dtype() == DType::F32 && !t.device().is_autodiff() && t.device() == Device::flex()
}

/// The tensor's values as a row-major `Vec<f32>`.
fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("checked to be f32 by `native`")
}

/// `burn::tensor::module::conv2d` with the same arguments, natively on the flex CPU device.
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in / groups, kh, kw]`, `bias [C_out]`
/// `-> [B, C_out, OH, OW]`
pub fn conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
) -> Tensor<4> {
    let [b, c_in, h, w] = x.dims();
    let [c_out, c_w, kh, kw] = weight.dims();
    let symmetric = options.padding.iter().all(|(begin, end)| begin == end);
    let shape = ConvShape {
        input: [b, c_in, h, w],
        c_out,
        kernel: [kh, kw],
        stride: options.stride,
        padding: options.padding.map(|(begin, _)| begin),
        dilation: options.dilation,
    };
    let fits = options.groups == 1 && c_w == c_in && symmetric && shape.output().is_some();
    if !(fits && native(&x) && native(&weight) && bias.as_ref().is_none_or(native)) {
        return burn::tensor::module::conv2d(x, weight, bias, options);
    }
    let device = x.device();
    let out = conv::conv2d(
        &to_vec(x),
        &to_vec(weight),
        bias.map(to_vec).as_deref(),
        &shape,
    );
    let dims = shape.output().expect("checked above");
    Tensor::from_data(TensorData::new(out, dims), &device)
}

/// [`crate::splat_sum`] natively; the caller checks [`native`] for both tensors.
///
/// # Shapes
/// `values [B, C, H, W]`, `flow [B, 2, H, W]` (pixels) `-> [B, C, H, W]`
pub(crate) fn splat_sum(values: Tensor<4>, flow: Tensor<4>) -> Tensor<4> {
    let dims = values.dims();
    let device = values.device();
    let out = splat::splat_sum(&to_vec(values), &to_vec(flow), dims);
    Tensor::from_data(TensorData::new(out, dims), &device)
}

#[cfg(test)]
pub(crate) mod tests {
    use burn::tensor::Distribution;

    use super::*;

    /// `max |a - b|` over two value lists of the same length.
    pub(super) fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    fn max_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
        let a = a.into_data().try_to_vec::<f32>().unwrap();
        let b = b.into_data().try_to_vec::<f32>().unwrap();
        max_abs_diff(&a, &b)
    }

    #[test]
    fn the_native_convolution_equals_burns() {
        let device = Device::flex();
        for (input, weight, stride, padding) in [
            ([2, 16, 20, 24], [8, 16, 3, 3], 1, 1),
            ([1, 3, 47, 63], [16, 3, 11, 11], 4, 2),
            ([1, 8, 9, 9], [4, 8, 1, 1], 1, 0),
        ] {
            let x = Tensor::<4>::random(input, Distribution::Default, &device);
            let w = Tensor::<4>::random(weight, Distribution::Default, &device);
            let b = Tensor::<1>::random([weight[0]], Distribution::Default, &device);
            let options = ConvOptions::new([stride; 2], [padding; 2], [1, 1], 1);
            let ours = conv2d(x.clone(), w.clone(), Some(b.clone()), options.clone());
            let burns = burn::tensor::module::conv2d(x, w, Some(b), options);
            assert_eq!(ours.dims(), burns.dims());
            let err = max_diff(ours, burns);
            assert!(err < 1e-4, "{input:?} * {weight:?}: {err}");
        }
    }

    #[test]
    fn the_native_splat_equals_the_tensor_splat_with_taps_outside_and_non_finite_flow() {
        let plain = Device::flex();
        let tracked = Device::flex().autodiff();
        let values = Tensor::<4>::random([2, 5, 13, 17], Distribution::Default, &plain);
        // Displacements up to 10 pixels: many taps leave the frame.
        let mut flow =
            Tensor::<4>::random([2, 2, 13, 17], Distribution::Uniform(-10.0, 10.0), &plain)
                .into_data()
                .try_to_vec::<f32>()
                .unwrap();
        flow[3] = f32::NAN;
        flow[40] = f32::INFINITY;
        let flow = Tensor::<4>::from_data(TensorData::new(flow, [2, 2, 13, 17]), &plain);
        assert!(native(&values) && native(&flow));
        let ours = crate::splat_sum(values.clone(), flow.clone());
        let generic = crate::splat_sum(
            Tensor::from_data(values.into_data(), &tracked),
            Tensor::from_data(flow.into_data(), &tracked),
        );
        assert!(!native(&generic));
        let generic = Tensor::<4>::from_data(generic.into_data(), &plain);
        let err = max_diff(ours, generic);
        assert!(err < 1e-5, "{err}");
    }
}
