//! The native convolution as an operation of Burn's autodiff graph on flex, so that training
//! runs the same kernels as inference: the forward is [`conv::conv2d`], the backward
//! [`conv_grad::conv2d_input_grad`] and [`conv_grad::conv2d_weight_grad`] (Burn's own flex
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

use super::conv::{self, ConvShape};
use super::conv_grad;

/// Flex under autodiff without gradient checkpointing (what `Device::flex().autodiff()` is).
type Tracked = Autodiff<Flex>;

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

/// The backward step: both gradients from the saved input and weight.
#[derive(Debug)]
struct NativeConv2d;

/// What the backward step keeps: the input and the weight (contiguous) and the geometry.
#[derive(Clone, Debug)]
struct Saved {
    x: FlexTensor,
    weight: FlexTensor,
    shape: ConvShape,
}

impl Backward<Flex, 2> for NativeConv2d {
    type State = Saved;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_weight] = ops.parents;
        let grad = contiguous(grads.consume::<Flex>(&ops.node)).expect("an f32 gradient");
        let Saved { x, weight, shape } = ops.state;
        let [c_out, c_in, kh, kw] = [
            shape.c_out,
            shape.input[1],
            shape.kernel[0],
            shape.kernel[1],
        ];
        if let Some(node) = node_x {
            let gx = conv_grad::conv2d_input_grad(values(&grad), values(&weight), &shape);
            grads.register::<Flex>(node.id, flex_tensor(gx, shape.input));
        }
        if let Some(node) = node_weight {
            let gw = conv_grad::conv2d_weight_grad(values(&x), values(&grad), &shape);
            grads.register::<Flex>(node.id, flex_tensor(gw, [c_out, c_in, kh, kw]));
        }
    }
}

/// `conv(x, weight)` (no bias) as a tracked operation when both tensors are flex f32 tensors
/// under autodiff; `None` otherwise (the caller then uses Burn's operator).
pub(super) fn conv2d(x: &Tensor<4>, weight: &Tensor<4>, shape: &ConvShape) -> Option<Tensor<4>> {
    let x = x.clone().try_into_primitive::<Tracked>().ok()?;
    let weight = weight.clone().try_into_primitive::<Tracked>().ok()?;
    let xv = contiguous(x.clone().into_primitive())?;
    let wv = contiguous(weight.clone().into_primitive())?;
    let dims = shape.output()?;
    let out = flex_tensor(conv::conv2d(values(&xv), values(&wv), None, shape), dims);
    let out = match NativeConv2d
        .prepare::<NoCheckpointing>([x.node(), weight.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(
            Saved {
                x: xv,
                weight: wv,
                shape: *shape,
            },
            out,
        ),
        OpsKind::UnTracked(prep) => prep.finish(out),
    };
    Some(Tensor::from_primitive::<Tracked>(out))
}
