//! Training-mode NoiseBN (+ ReLU) as one native operation of Burn's autodiff graph on flex:
//! the forward and backward kernels are `kernels::batch_norm`'s (why it is fused, and what it
//! measured, is said there); this file is the Burn glue.

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::prelude::*;
use kernels::batch_norm::{EPS, Norm, backward, forward};

use super::tracked::{Tracked, contiguous, flex_tensor, values};

/// The backward step of [`noise_bn`].
#[derive(Debug)]
struct NoiseBnBackward;

/// What the backward step keeps: the input (shared with its producer) and the constants.
#[derive(Clone, Debug)]
struct Saved {
    x: FlexTensor,
    norm: Norm,
}

impl Backward<Flex, 3> for NoiseBnBackward {
    type State = Saved;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_gain, node_bias] = ops.parents;
        let dy = contiguous(grads.consume::<Flex>(&ops.node)).expect("an f32 gradient");
        let Saved { x, norm } = ops.state;
        let (dx, d_gain, d_bias) = backward(values(&x), values(&dy), &norm);
        let [b, c, _, _] = norm.dims;
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, flex_tensor(dx, norm.dims));
        }
        if let Some(node) = node_gain {
            grads.register::<Flex>(node.id, flex_tensor(d_gain, [b, c]));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, flex_tensor(d_bias, [b, c]));
        }
    }
}

/// Training-mode NoiseBN (+ ReLU) of `x` on flex under autodiff: `(y, mean [C], var [C])`,
/// the statistics for the stored running averages. With a `mask` (the partial batch norm) the
/// sums are divided by `sum(mask) + eps` instead of the count of batch and pixels. `None` when
/// the tensors are not flex f32 tensors under autodiff.
///
/// # Shapes
/// `x [B, C, H, W]`, `gain, bias [B, C]` (`g` and `beta`), `mask [B, C or 1, H, W]`
/// `-> [B, C, H, W]`
pub(crate) fn noise_bn(
    x: &Tensor<4>,
    gain: &Tensor<2>,
    bias: &Tensor<2>,
    mask: Option<&Tensor<4>>,
    relu: bool,
) -> Option<(Tensor<4>, Vec<f32>, Vec<f32>)> {
    let dims = x.dims();
    let [b, c, h, w] = dims;
    let mask_fits = mask.is_none_or(|m| {
        let [mb, mc, mh, mw] = m.dims();
        [mb, mh, mw] == [b, h, w] && (mc == 1 || mc == c)
    });
    if !super::enabled() || gain.dims() != [b, c] || bias.dims() != [b, c] || !mask_fits {
        return None;
    }
    let x = x.clone().try_into_primitive::<Tracked>().ok()?;
    let gain = gain.clone().try_into_primitive::<Tracked>().ok()?;
    let bias = bias.clone().try_into_primitive::<Tracked>().ok()?;
    let xv = contiguous(x.clone().into_primitive())?;
    let gv = contiguous(gain.clone().into_primitive())?;
    let bv = contiguous(bias.clone().into_primitive())?;
    let count = match mask {
        None => vec![(b * h * w) as f64; c],
        Some(m) => {
            let sums: Vec<f32> = (m.clone().sum_dims(&[0, 2, 3]) + EPS)
                .into_data()
                .try_to_vec::<f32>()
                .ok()?;
            (0..c).map(|ch| f64::from(sums[ch % sums.len()])).collect()
        }
    };
    let (y, norm, var) = forward(values(&xv), dims, values(&gv), values(&bv), &count, relu);
    let mean = norm.mean.clone();
    let y = flex_tensor(y, dims);
    let y = match NoiseBnBackward
        .prepare::<NoCheckpointing>([x.node(), gain.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(Saved { x: xv, norm }, y),
        OpsKind::UnTracked(prep) => prep.finish(y),
    };
    Some((Tensor::from_primitive::<Tracked>(y), mean, var))
}

#[cfg(test)]
mod tests {
    use burn::tensor::Distribution;

    use super::*;
    use crate::cpu::tests::max_abs_diff;

    fn vec4(t: Tensor<4>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    fn vec2(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    /// The official formula with Burn's operators (what `NoiseBn` ran before).
    fn reference(
        x: Tensor<4>,
        gain: Tensor<2>,
        bias: Tensor<2>,
        mask: Option<Tensor<4>>,
        relu: bool,
    ) -> Tensor<4> {
        let [b, c, _, _] = x.dims();
        let (mean, mean_sq) = match mask {
            None => (
                x.clone().mean_dims(&[0, 2, 3]),
                x.clone().powi_scalar(2).mean_dims(&[0, 2, 3]),
            ),
            Some(m) => {
                let count = m.sum_dims(&[0, 2, 3]) + EPS;
                (
                    x.clone().sum_dims(&[0, 2, 3]) / count.clone(),
                    x.clone().powi_scalar(2).sum_dims(&[0, 2, 3]) / count,
                )
            }
        };
        let var = mean_sq - mean.clone().powi_scalar(2);
        let scale = (var + EPS).sqrt().recip() * gain.reshape([b, c, 1, 1]);
        let shift = mean * scale.clone() - bias.reshape([b, c, 1, 1]);
        let y = x * scale - shift;
        if relu {
            burn::tensor::activation::relu(y)
        } else {
            y
        }
    }

    #[test]
    fn the_fused_noise_bn_has_the_formulas_values_and_gradients() {
        let device = Device::flex().autodiff();
        let dims = [3, 4, 6, 5];
        for (relu, masked) in [(true, false), (false, false), (true, true)] {
            let x0 = Tensor::<4>::random(dims, Distribution::Normal(0.3, 1.5), &device);
            let g0 = Tensor::<2>::random([3, 4], Distribution::Uniform(0.5, 1.5), &device);
            let b0 = Tensor::<2>::random([3, 4], Distribution::Normal(0.0, 0.5), &device);
            let r = Tensor::<4>::random(dims, Distribution::Normal(0.0, 1.0), &device);
            let mask = masked.then(|| {
                Tensor::<4>::random([3, 1, 6, 5], Distribution::Uniform(0.0, 1.0), &device)
                    .greater_elem(0.3)
                    .float()
            });
            let run = |fused: bool| {
                let (x, g, b) = (
                    x0.clone().detach().require_grad(),
                    g0.clone().detach().require_grad(),
                    b0.clone().detach().require_grad(),
                );
                let y = if fused {
                    noise_bn(&x, &g, &b, mask.as_ref(), relu).unwrap().0
                } else {
                    reference(x.clone(), g.clone(), b.clone(), mask.clone(), relu)
                };
                let grads = (y.clone() * r.clone()).sum().backward();
                (
                    vec4(y),
                    vec4(x.grad(&grads).unwrap()),
                    vec2(g.grad(&grads).unwrap()),
                    vec2(b.grad(&grads).unwrap()),
                )
            };
            let (y, dx, dg, db) = run(true);
            let (y_r, dx_r, dg_r, db_r) = run(false);
            let case = format!("relu {relu}, masked {masked}");
            assert!(max_abs_diff(&y, &y_r) < 1e-5, "{case}: forward");
            assert!(max_abs_diff(&dx, &dx_r) < 1e-4, "{case}: dx");
            assert!(max_abs_diff(&dg, &dg_r) < 1e-4, "{case}: d gain");
            assert!(max_abs_diff(&db, &db_r) < 1e-4, "{case}: d bias");
        }
    }
}
