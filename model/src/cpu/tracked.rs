//! The native convolution as an operation of Burn's autodiff graph on flex, so that training
//! runs the same kernels as inference: the forward is [`kernels::conv2d`], the backward
//! [`kernels::conv2d_input_grad`] and [`kernels::conv2d_weight_grad`] (Burn's own flex
//! backward computes the weight gradient as a convolution whose kernel is the whole output
//! gradient, a gemm with nine columns).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::{Autodiff, Flex};
use burn::prelude::*;
use burn::tensor::{DType, TensorData};

use kernels::ConvShape;

/// Flex under autodiff without gradient checkpointing (what `Device::flex().autodiff()` is).
pub(super) type Tracked = Autodiff<Flex>;

/// The values of a flex f32 tensor, row-major and contiguous (copied only when they are not).
pub(super) fn contiguous(t: FlexTensor) -> Option<FlexTensor> {
    if t.dtype() != DType::F32 {
        return None;
    }
    Some(if t.as_slice::<f32>().is_some() {
        t
    } else {
        t.to_contiguous()
    })
}

/// The f32 values of a tensor made by [`contiguous`].
pub(super) fn values(t: &FlexTensor) -> &[f32] {
    t.as_slice::<f32>().expect("made contiguous f32")
}

/// A flex tensor of the given shape holding `values`.
pub(super) fn flex_tensor<const D: usize>(values: Vec<f32>, dims: [usize; D]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, dims))
}

/// The backward step: the input's and the weight's gradients from the saved input and weight
/// (and the bias's, the sums of the output gradient, with `N = 3`).
#[derive(Debug)]
struct NativeConv2d<const N: usize>;

/// What the backward step keeps: the input and the weight (contiguous) and the geometry.
#[derive(Clone, Debug)]
struct Saved {
    x: FlexTensor,
    weight: FlexTensor,
    shape: ConvShape,
}

impl<const N: usize> Backward<Flex, N> for NativeConv2d<N> {
    type State = Saved;

    fn backward(
        self,
        ops: Ops<Self::State, N>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let grad = contiguous(grads.consume::<Flex>(&ops.node)).expect("an f32 gradient");
        let Saved { x, weight, shape } = ops.state;
        let [c_out, c_in, kh, kw] = [
            shape.c_out,
            shape.input[1],
            shape.kernel[0],
            shape.kernel[1],
        ];
        let mut parents = ops.parents.into_iter();
        if let Some(node) = parents.next().flatten() {
            let gx = kernels::conv2d_input_grad(values(&grad), values(&weight), &shape);
            grads.register::<Flex>(node.id, flex_tensor(gx, shape.input));
        }
        if let Some(node) = parents.next().flatten() {
            let gw = kernels::conv2d_weight_grad(values(&x), values(&grad), &shape);
            grads.register::<Flex>(node.id, flex_tensor(gw, [c_out, c_in, kh, kw]));
        }
        if let Some(node) = parents.next().flatten() {
            let gb = kernels::conv2d_bias_grad(values(&grad), &shape);
            grads.register::<Flex>(node.id, flex_tensor(gb, [c_out]));
        }
    }
}

/// `conv(x, weight) + bias` as a tracked operation when the tensors are flex f32 tensors under
/// autodiff; `None` otherwise (the caller then uses Burn's operator).
pub(super) fn conv2d(
    x: &Tensor<4>,
    weight: &Tensor<4>,
    bias: Option<&Tensor<1>>,
    shape: &ConvShape,
) -> Option<Tensor<4>> {
    let x = x.clone().try_into_primitive::<Tracked>().ok()?;
    let weight = weight.clone().try_into_primitive::<Tracked>().ok()?;
    let bias = match bias {
        Some(b) => Some(b.clone().try_into_primitive::<Tracked>().ok()?),
        None => None,
    };
    let xv = contiguous(x.clone().into_primitive())?;
    let wv = contiguous(weight.clone().into_primitive())?;
    let bv = match &bias {
        Some(b) => Some(contiguous(b.clone().into_primitive())?),
        None => None,
    };
    let dims = shape.output()?;
    let out = kernels::conv2d(values(&xv), values(&wv), bv.as_ref().map(values), shape);
    let out = flex_tensor(out, dims);
    let saved = Saved {
        x: xv,
        weight: wv,
        shape: *shape,
    };
    let out = match bias {
        None => match NativeConv2d::<2>
            .prepare::<NoCheckpointing>([x.node(), weight.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(saved, out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        },
        Some(bias) => match NativeConv2d::<3>
            .prepare::<NoCheckpointing>([x.node(), weight.node(), bias.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(saved, out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        },
    };
    Some(Tensor::from_primitive::<Tracked>(out))
}
