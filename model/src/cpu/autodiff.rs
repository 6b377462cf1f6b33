//! The native kernels around the convolutions as operations of Burn's autodiff graph on flex
//! (average pooling, bilinear x2 upsampling, the partial convolution's rescaling, the softmax
//! splat), so that
//! training runs them as one pass forward and one backward instead of Burn's chains of
//! broadcast operators, each with a temporary. Untracked inputs (masks) record nothing.

use std::mem::MaybeUninit;

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::prelude::*;
use rayon::prelude::*;

use super::tracked::{Tracked, contiguous, flex_tensor, values};
use kernels::pool::{self, PoolKind, PoolShape};
use kernels::resample;
use kernels::splat;

/// A linear map of one tensor whose adjoint needs only the geometry.
#[derive(Clone, Copy, Debug)]
pub(super) enum Linear {
    /// Average pooling, padding counted.
    AvgPool(PoolShape),
    /// Bilinear x2 upsampling of `[B, C, H, W]`.
    BilinearUp2([usize; 4]),
}

impl Linear {
    fn input(&self) -> [usize; 4] {
        match self {
            Self::AvgPool(s) => s.input,
            Self::BilinearUp2(dims) => *dims,
        }
    }

    fn output(&self) -> Option<[usize; 4]> {
        match self {
            Self::AvgPool(s) => s.output(),
            Self::BilinearUp2([b, c, h, w]) => Some([*b, *c, 2 * h, 2 * w]),
        }
    }

    fn forward(&self, x: &[f32]) -> Vec<f32> {
        match self {
            Self::AvgPool(s) => pool::pool2d(x, s, PoolKind::Avg),
            Self::BilinearUp2(dims) => resample::bilinear_up2(x, *dims),
        }
    }

    fn adjoint(&self, g: &[f32]) -> Vec<f32> {
        match self {
            Self::AvgPool(s) => pool::avg_pool2d_backward(g, s),
            Self::BilinearUp2(dims) => resample::bilinear_up2_backward(g, *dims),
        }
    }
}

#[derive(Debug)]
struct LinearBackward;

impl Backward<Flex, 1> for LinearBackward {
    type State = Linear;

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node] = ops.parents;
        let g = contiguous(grads.consume::<Flex>(&ops.node)).expect("an f32 gradient");
        if let Some(node) = node {
            let map = ops.state;
            grads.register::<Flex>(node.id, flex_tensor(map.adjoint(values(&g)), map.input()));
        }
    }
}

/// `map(x)` as an operation on flex under autodiff; `None` when `x` is not a flex f32 tensor
/// under autodiff or the map does not fit it.
pub(super) fn linear(x: &Tensor<4>, map: Linear) -> Option<Tensor<4>> {
    if !super::enabled() || x.dims() != map.input() {
        return None;
    }
    let dims = map.output()?;
    let x = x.clone().try_into_primitive::<Tracked>().ok()?;
    let xv = contiguous(x.clone().into_primitive())?;
    let out = flex_tensor(map.forward(values(&xv)), dims);
    let out = match LinearBackward
        .prepare::<NoCheckpointing>([x.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(map, out),
        OpsKind::UnTracked(prep) => prep.finish(out),
    };
    Some(Tensor::from_primitive::<Tracked>(out))
}

/// The partial convolution's rescaling `(raw * ratio + bias) * update` (`ratio` and `update`
/// are constants of the mask).
#[derive(Debug)]
struct RescaleBackward;

#[derive(Clone, Debug)]
struct Rescale {
    ratio: FlexTensor,
    update: FlexTensor,
    dims: [usize; 4],
}

impl Backward<Flex, 2> for RescaleBackward {
    type State = Rescale;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_raw, node_bias] = ops.parents;
        let g = contiguous(grads.consume::<Flex>(&ops.node)).expect("an f32 gradient");
        let Rescale {
            ratio,
            update,
            dims,
        } = ops.state;
        let [b, c, h, w] = dims;
        let hw = h * w;
        let (g, ratio, update) = (values(&g), values(&ratio), values(&update));
        let mask = |i: usize| {
            let image = i / c;
            (
                &ratio[image * hw..(image + 1) * hw],
                &update[image * hw..(image + 1) * hw],
            )
        };
        if let Some(node) = node_raw {
            let write = |d: &mut [MaybeUninit<f32>]| {
                d.par_chunks_mut(hw.max(1))
                    .zip(g.par_chunks(hw.max(1)))
                    .enumerate()
                    .for_each(|(i, (d, g))| {
                        let (r, u) = mask(i);
                        for (((d, &g), &r), &u) in d.iter_mut().zip(g).zip(r).zip(u) {
                            *d = MaybeUninit::new(g * u * r);
                        }
                    })
            };
            // SAFETY: the planes of `d` and of `g` pair up one to one (same length), and
            // each value of every plane is written.
            let d = unsafe { kernels::scratch::written_by(g.len(), write) };
            grads.register::<Flex>(node.id, flex_tensor(d, dims));
        }
        if let Some(node) = node_bias {
            let planes: Vec<f64> = g
                .par_chunks(hw)
                .enumerate()
                .map(|(i, g)| {
                    let (_, u) = mask(i);
                    g.iter().zip(u).map(|(&g, &u)| (g * u) as f64).sum()
                })
                .collect();
            let d: Vec<f32> = (0..c)
                .map(|ch| (0..b).map(|i| planes[i * c + ch]).sum::<f64>() as f32)
                .collect();
            grads.register::<Flex>(node.id, flex_tensor(d, [c]));
        }
    }
}

/// [`super::partial_rescale`] as an operation on flex under autodiff (gradients for `raw` and
/// `bias`; `ratio` and `update` must be untracked); `None` when the tensors are not flex f32
/// tensors under autodiff.
pub(super) fn partial_rescale(
    raw: &Tensor<4>,
    ratio: &Tensor<4>,
    bias: &Tensor<1>,
    update: &Tensor<4>,
) -> Option<Tensor<4>> {
    if !super::enabled() || ratio.is_tracked() || update.is_tracked() {
        return None;
    }
    let dims = raw.dims();
    let [_, c, h, w] = dims;
    let hw = h * w;
    let raw = raw.clone().try_into_primitive::<Tracked>().ok()?;
    let bias = bias.clone().try_into_primitive::<Tracked>().ok()?;
    let flex = |t: &Tensor<4>| {
        contiguous(
            t.clone()
                .try_into_primitive::<Tracked>()
                .ok()?
                .into_primitive(),
        )
    };
    let (ratio, update) = (flex(ratio)?, flex(update)?);
    let rv = contiguous(raw.clone().into_primitive())?;
    let bv = contiguous(bias.clone().into_primitive())?;
    let (r, u, bias_v) = (values(&ratio), values(&update), values(&bv));
    let len: usize = dims.iter().product();
    let write = |out: &mut [MaybeUninit<f32>]| {
        out.par_chunks_mut(hw.max(1))
            .zip(values(&rv).par_chunks(hw.max(1)))
            .enumerate()
            .for_each(|(i, (o, x))| {
                let image = i / c;
                let (r, u) = (
                    &r[image * hw..(image + 1) * hw],
                    &u[image * hw..(image + 1) * hw],
                );
                let add = bias_v[i % c];
                for (((o, &x), &r), &u) in o.iter_mut().zip(x).zip(r).zip(u) {
                    *o = MaybeUninit::new((x * r + add) * u);
                }
            })
    };
    // SAFETY: `raw` has the `len` values of `dims`, so its planes pair up one to one with
    // those of the output, and each value of every plane is written.
    let out = unsafe { kernels::scratch::written_by(len, write) };
    let out = flex_tensor(out, dims);
    let out = match RescaleBackward
        .prepare::<NoCheckpointing>([raw.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(
            Rescale {
                ratio,
                update,
                dims,
            },
            out,
        ),
        OpsKind::UnTracked(prep) => prep.finish(out),
    };
    Some(Tensor::from_primitive::<Tracked>(out))
}

/// The summation splat of `values` by `flow`, differentiable in both.
#[derive(Debug)]
struct SplatBackward;

#[derive(Clone, Debug)]
struct Splatted {
    values: FlexTensor,
    flow: FlexTensor,
    dims: [usize; 4],
}

impl Backward<Flex, 2> for SplatBackward {
    type State = Splatted;

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_values, node_flow] = ops.parents;
        let g = contiguous(grads.consume::<Flex>(&ops.node)).expect("an f32 gradient");
        let Splatted {
            values: source,
            flow,
            dims,
        } = ops.state;
        let (d_values, d_flow) = splat::splat_sum_backward(
            values(&source),
            values(&flow),
            values(&g),
            dims,
            node_values.is_some(),
            node_flow.is_some(),
        );
        let [b, _, h, w] = dims;
        if let Some(node) = node_values {
            grads.register::<Flex>(node.id, flex_tensor(d_values, dims));
        }
        if let Some(node) = node_flow {
            grads.register::<Flex>(node.id, flex_tensor(d_flow, [b, 2, h, w]));
        }
    }
}

/// [`crate::splat_sum`] as an operation on flex under autodiff; `None` when the tensors are not
/// flex f32 tensors under autodiff or their shapes do not fit.
pub(super) fn splat_sum(source: &Tensor<4>, flow: &Tensor<4>) -> Option<Tensor<4>> {
    let dims = source.dims();
    let [b, _, h, w] = dims;
    if !super::enabled() || flow.dims() != [b, 2, h, w] {
        return None;
    }
    let source = source.clone().try_into_primitive::<Tracked>().ok()?;
    let flow = flow.clone().try_into_primitive::<Tracked>().ok()?;
    let vv = contiguous(source.clone().into_primitive())?;
    let fv = contiguous(flow.clone().into_primitive())?;
    let out = flex_tensor(splat::splat_sum(values(&vv), values(&fv), dims), dims);
    let out = match SplatBackward
        .prepare::<NoCheckpointing>([source.node(), flow.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(
            Splatted {
                values: vv,
                flow: fv,
                dims,
            },
            out,
        ),
        OpsKind::UnTracked(prep) => prep.finish(out),
    };
    Some(Tensor::from_primitive::<Tracked>(out))
}

#[cfg(test)]
mod tests {
    use burn::tensor::Distribution;
    use burn::tensor::module::{avg_pool2d, max_pool2d};
    use burn::tensor::ops::{AvgPoolOptions, MaxPoolOptions};

    use crate::cpu::tests::max_abs_diff;

    use super::*;

    fn vec4(t: Tensor<4>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    /// `(f(x), d sum(f(x) r) / dx)` for a leaf `x` on the autodiff device.
    fn value_and_grad(x: &Tensor<4>, f: impl Fn(Tensor<4>) -> Tensor<4>) -> (Vec<f32>, Vec<f32>) {
        let x = x.clone().detach().require_grad();
        let y = f(x.clone());
        // Fixed weights, the same for every run.
        let dims = y.dims();
        let r = crate::cpu::tests::values(dims.iter().product(), 9);
        let r = Tensor::<4>::from_data(TensorData::new(r, dims), &y.device());
        let grads = (y.clone() * r).sum().backward();
        (vec4(y), vec4(x.grad(&grads).unwrap()))
    }

    #[test]
    fn the_tracked_average_pooling_has_burns_values_and_gradients() {
        let device = Device::flex().autodiff();
        for (dims, k, s, p) in [
            ([2, 3, 17, 16], 3, 2, 1),
            ([1, 2, 9, 11], 3, 1, 1),
            ([1, 2, 12, 10], 2, 2, 0),
        ] {
            let x = Tensor::<4>::random(dims, Distribution::Normal(0.0, 1.0), &device);
            let ours = value_and_grad(&x, |x| crate::cpu::avg_pool2d(x, k, s, p));
            let burns = value_and_grad(&x, |x| {
                avg_pool2d(
                    x,
                    AvgPoolOptions::new([k; 2])
                        .with_stride([s; 2])
                        .with_padding([p; 2])
                        .with_count_include_pad(true),
                )
            });
            assert!(max_abs_diff(&ours.0, &burns.0) < 1e-6, "{dims:?}: values");
            assert!(max_abs_diff(&ours.1, &burns.1) < 1e-6, "{dims:?}: gradient");
        }
    }

    #[test]
    fn the_tracked_bilinear_upsampling_has_the_tensor_forms_values_and_gradients() {
        let device = Device::flex().autodiff();
        for dims in [[2, 3, 5, 7], [1, 2, 1, 4], [1, 1, 3, 1]] {
            let x = Tensor::<4>::random(dims, Distribution::Normal(0.0, 1.0), &device);
            let ours = value_and_grad(&x, crate::layers::bilinear_up2);
            let tensor_form = value_and_grad(&x, crate::layers::bilinear_up2_tensor);
            assert_eq!(ours.0, tensor_form.0, "{dims:?}: values");
            assert!(
                max_abs_diff(&ours.1, &tensor_form.1) < 1e-6,
                "{dims:?}: gradient"
            );
        }
    }

    #[test]
    fn the_tracked_partial_rescale_has_the_formulas_values_and_gradients() {
        let device = Device::flex().autodiff();
        let raw = Tensor::<4>::random([2, 3, 4, 5], Distribution::Default, &device);
        let ratio = Tensor::<4>::random([2, 1, 4, 5], Distribution::Uniform(1.0, 3.0), &device);
        let update = Tensor::<4>::random([2, 1, 4, 5], Distribution::Default, &device).round();
        let bias0 = Tensor::<1>::random([3], Distribution::Default, &device);
        let run = |fused: bool| {
            let bias = bias0.clone().detach().require_grad();
            let (y, d_raw) = value_and_grad(&raw, |raw| {
                if fused {
                    partial_rescale(&raw, &ratio, &bias, &update).unwrap()
                } else {
                    (raw * ratio.clone() + bias.clone().reshape([1, 3, 1, 1])) * update.clone()
                }
            });
            // The bias gradient of the same loss.
            let y2 = if fused {
                partial_rescale(&raw, &ratio, &bias, &update).unwrap()
            } else {
                (raw.clone() * ratio.clone() + bias.clone().reshape([1, 3, 1, 1])) * update.clone()
            };
            let r = crate::cpu::tests::values(2 * 3 * 4 * 5, 9);
            let r = Tensor::<4>::from_data(TensorData::new(r, [2, 3, 4, 5]), &device);
            let grads = (y2 * r).sum().backward();
            let d_bias = bias
                .grad(&grads)
                .unwrap()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap();
            (y, d_raw, d_bias)
        };
        let (y, d_raw, d_bias) = run(true);
        let (y_r, d_raw_r, d_bias_r) = run(false);
        assert_eq!(y, y_r);
        assert!(max_abs_diff(&d_raw, &d_raw_r) < 1e-6);
        assert!(max_abs_diff(&d_bias, &d_bias_r) < 1e-5);
    }

    #[test]
    fn the_tracked_splat_has_the_tensor_forms_values_and_gradients() {
        let device = Device::flex().autodiff();
        let dims = [2, 3, 9, 11];
        let values = Tensor::<4>::random(dims, Distribution::Normal(0.0, 1.0), &device);
        // Displacements up to 4 pixels: some taps leave the frame.
        let flow = Tensor::<4>::random([2, 2, 9, 11], Distribution::Uniform(-4.0, 4.0), &device);
        let run = |native: bool| {
            let (v, f) = (
                values.clone().detach().require_grad(),
                flow.clone().detach().require_grad(),
            );
            let y = if native {
                crate::splat_sum(v.clone(), f.clone())
            } else {
                crate::splat::splat_sum_tensor(v.clone(), f.clone())
            };
            let r = crate::cpu::tests::values(dims.iter().product(), 3);
            let r = Tensor::<4>::from_data(TensorData::new(r, dims), &device);
            let grads = (y.clone() * r).sum().backward();
            (
                vec4(y),
                vec4(v.grad(&grads).unwrap()),
                vec4(f.grad(&grads).unwrap()),
            )
        };
        let (y, dv, df) = run(true);
        let (y_t, dv_t, df_t) = run(false);
        assert!(max_abs_diff(&y, &y_t) < 1e-5, "values");
        assert!(max_abs_diff(&dv, &dv_t) < 1e-5, "d values");
        assert!(max_abs_diff(&df, &df_t) < 1e-4, "d flow");
    }

    #[test]
    fn a_constant_is_max_pooled_natively_under_autodiff() {
        let device = Device::flex().autodiff();
        let x = Tensor::<4>::random([1, 2, 9, 8], Distribution::Default, &device);
        assert!(!x.is_tracked());
        let ours = crate::cpu::max_pool2d(x.clone(), 3, 2, 1);
        let burns = max_pool2d(
            x,
            MaxPoolOptions::new([3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1]),
        );
        assert!(!ours.is_tracked());
        assert_eq!(vec4(ours), vec4(burns));
    }
}
