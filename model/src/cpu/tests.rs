//! The glue against Burn's operators: values and gradients of every native operation.

use burn::tensor::Distribution;

use super::*;

/// `n` deterministic values in [-1, 1) (a different sequence per `seed`).
pub(super) fn values(n: usize, seed: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (((i * 7919 + seed * 104729) % 2003) as f32 / 1001.5) - 1.0)
        .collect()
}

/// `max |a - b|` over two value lists of the same length; NaN if any difference is NaN
/// (`f32::max` would drop it), so that a NaN fails every `err <= tolerance` check.
pub(super) fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m })
}

fn max_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
    let a = a.into_data().try_to_vec::<f32>().unwrap();
    let b = b.into_data().try_to_vec::<f32>().unwrap();
    max_abs_diff(&a, &b)
}

#[test]
fn the_motion_translators_fused_passes_equal_burns_operators() {
    use crate::layers::{bilinear_up2_tensor, nearest_up2};
    let device = Device::flex();
    // The official upsampling of one part (bilinear but for channel 3, nearest there), as
    // `motion::up` does, but on Burn's operators: `up` itself runs the native bilinear
    // kernel, which shares its plane routine with `up_cat_relu`.
    let up = |x: Tensor<4>| {
        let c = x.dims()[1];
        let mut parts = vec![bilinear_up2_tensor(x.clone().narrow(1, 0, 3.min(c)))];
        if c > 3 {
            parts.push(nearest_up2(x.clone().narrow(1, 3, 1)));
        }
        if c > 4 {
            parts.push(bilinear_up2_tensor(x.narrow(1, 4, c - 4)));
        }
        Tensor::cat(parts, 1)
    };
    for ([b, h, w], ca, cb) in [
        ([1, 5, 7], 6, 5),
        ([2, 1, 1], 3, 8),
        ([1, 4, 4], 2, 4),
        ([1, 3, 2], 5, 1),
        ([1, 9, 37], 4, 6),
    ] {
        let a = Tensor::<4>::random([b, ca, h, w], Distribution::Default, &device) - 0.5;
        let c = Tensor::<4>::random([b, cb, h, w], Distribution::Default, &device) - 0.5;
        let ours = up_cat_relu(&[a.clone(), c.clone()]).expect("native");
        let burns = burn::tensor::activation::relu(Tensor::cat(vec![up(a), up(c)], 1));
        assert_eq!(ours.dims(), burns.dims());
        // Bit-identical: the same float operations in the same order.
        assert_eq!(
            max_diff(ours, burns),
            0.0,
            "{b}x{h}x{w}, {ca} + {cb} channels"
        );
    }
    for dims in [[1, 3, 6, 5], [2, 4, 1, 3]] {
        let h = Tensor::<4>::random(dims, Distribution::Default, &device) * 3.0;
        let [b, c, hh, ww] = dims;
        let gb = Tensor::<4>::random([b, 2 * c, hh, ww], Distribution::Default, &device);
        let ours = modulate(&h, &gb).expect("native");
        let (gamma, beta) = (gb.clone().narrow(1, 0, c), gb.narrow(1, c, c));
        let burns = burn_instance_norm(h.clone()) * (gamma + 1.0) + beta;
        let err = max_diff(ours, burns);
        assert!(err < 1e-5, "{dims:?}: {err}");
        for relu in [false, true] {
            let ours = super::instance_norm(h.clone(), relu);
            let burns = super::relu_if(burn_instance_norm(h.clone()), relu);
            let err = max_diff(ours, burns);
            assert!(err < 1e-5, "instance norm {dims:?}, relu {relu}: {err}");
        }
    }
}

/// Instance normalisation by Burn's operators (the definition the native pass is held to).
fn burn_instance_norm(x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let flat = x.reshape([b, c, h * w]);
    let mean = flat.clone().mean_dim(2);
    let centred = flat - mean;
    let var = centred.clone().powi_scalar(2).mean_dim(2);
    (centred / (var + 1e-5).sqrt()).reshape([b, c, h, w])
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
fn a_weight_s_transformed_kernel_is_kept_while_it_lives_and_never_stale() {
    let device = Device::flex();
    // 64 -> 32 channels at 40x40: Winograd's F(2x2, 3x3), whose kernels the cache keeps.
    let x = Tensor::<4>::random([1, 64, 40, 40], Distribution::Default, &device);
    let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    let reference =
        |w: &Tensor<4>| burn::tensor::module::conv2d(x.clone(), w.clone(), None, options.clone());
    let ours = |w: &Tensor<4>| conv2d(x.clone(), w.clone(), None, options.clone());
    let held = |w: &Tensor<4>| kernel_cache::holds(&flex_values(w.clone()));
    // Relative to the largest output (~150: 576 products of values in [0, 1)).
    let close = |a: Tensor<4>, b: Tensor<4>| max_diff(a, b) < 1e-5 * 150.0;
    let w = Tensor::<4>::random([32, 64, 3, 3], Distribution::Default, &device);
    assert!(!held(&w));
    let first = ours(&w).into_data().try_to_vec::<f32>().unwrap();
    assert!(held(&w));
    // The second call takes the kept kernel: the same values exactly.
    assert_eq!(ours(&w).into_data().try_to_vec::<f32>().unwrap(), first);
    let want = reference(&w).into_data().try_to_vec::<f32>().unwrap();
    assert!(max_abs_diff(&first, &want) < 1e-5 * 150.0);
    // The weight changed in place (flex writes into a uniquely held buffer): its storage is
    // no longer the kept one, and the result is the new weight's.
    let w = w.mul_scalar(-2.0);
    assert!(!held(&w));
    assert!(close(ours(&w), reference(&w)));
    // Another weight of the same shape.
    let other = Tensor::<4>::random([32, 64, 3, 3], Distribution::Default, &device);
    assert!(close(ours(&other), reference(&other)));
}

#[test]
fn stacked_weights_convolve_as_their_concatenation_and_their_kernel_is_kept_while_all_live() {
    let device = Device::flex();
    let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    // 64 channels at 40x40 take F(4x4, 3x3) with a kept kernel; at 3x3, im2col (no kernel).
    for side in [40, 3] {
        let x = Tensor::<4>::random([1, 64, side, side], Distribution::Default, &device);
        let g = Tensor::<4>::random([24, 64, 3, 3], Distribution::Default, &device);
        let b = Tensor::<4>::random([8, 64, 3, 3], Distribution::Default, &device);
        let bias = Tensor::<1>::random([32], Distribution::Default, &device);
        let reference = |g: &Tensor<4>, b: &Tensor<4>| {
            let w = Tensor::cat(vec![g.clone(), b.clone()], 0);
            burn::tensor::module::conv2d(x.clone(), w, Some(bias.clone()), options.clone())
        };
        let ours = |g: &Tensor<4>, b: &Tensor<4>| {
            conv2d_stacked(
                x.clone(),
                &[g.clone(), b.clone()],
                Some(bias.clone()),
                options.clone(),
            )
        };
        let close = |a: Tensor<4>, b: Tensor<4>| max_diff(a, b) < 1e-5 * 150.0;
        let first = ours(&g, &b);
        assert_eq!(first.dims(), [1, 32, side, side]);
        assert!(close(first.clone(), reference(&g, &b)), "{side}");
        // Kept (where the algorithm has a kernel): the second call gives the same values.
        let held = |w: &Tensor<4>| kernel_cache::holds(&flex_values(w.clone()));
        assert_eq!(held(&g), side == 40);
        assert_eq!(max_diff(ours(&g, &b), first), 0.0);
        // One of the weights changed: the stack's kernel is not the kept one.
        let b = b.mul_scalar(-2.0);
        assert!(close(ours(&g, &b), reference(&g, &b)), "{side}");
    }
}

#[test]
fn the_tracked_convolution_has_burns_values_and_gradients() {
    let plain = Device::flex();
    let tracked = Device::flex().autodiff();
    for (input, weight, stride, padding, x_grad) in [
        ([2, 6, 11, 9], [5, 6, 3, 3], 1, 1, true),
        ([1, 3, 16, 16], [4, 3, 4, 4], 2, 1, true),
        ([1, 3, 30, 26], [4, 3, 11, 11], 4, 2, false),
        ([2, 4, 7, 8], [3, 4, 1, 1], 1, 0, true),
    ] {
        let x = Tensor::<4>::random(input, Distribution::Default, &plain);
        let w = Tensor::<4>::random(weight, Distribution::Default, &plain);
        let b = Tensor::<1>::random([weight[0]], Distribution::Default, &plain);
        let options = ConvOptions::new([stride; 2], [padding; 2], [1, 1], 1);
        let [_, _, kh, kw] = weight;
        let shape = ConvShape {
            input,
            c_out: weight[0],
            kernel: [kh, kw],
            stride: [stride; 2],
            padding: [padding; 2],
            dilation: [1, 1],
        };
        let out_dims = shape.output().unwrap();
        let r = Tensor::<4>::random(out_dims, Distribution::Default, &plain);
        let run = |native: bool| {
            let lift = |t: &Tensor<4>| Tensor::<4>::from_data(t.to_data(), &tracked);
            let xt = if x_grad {
                lift(&x).require_grad()
            } else {
                lift(&x)
            };
            let wt = lift(&w).require_grad();
            let bt = Tensor::<1>::from_data(b.to_data(), &tracked).require_grad();
            if native {
                assert!(tracked::conv2d(&xt, &wt, Some(&bt), &shape).is_some());
            }
            let out = if native {
                conv2d(xt.clone(), wt.clone(), Some(bt.clone()), options.clone())
            } else {
                burn::tensor::module::conv2d(
                    xt.clone(),
                    wt.clone(),
                    Some(bt.clone()),
                    options.clone(),
                )
            };
            let grads = (out.clone() * lift(&r)).sum().backward();
            let inner = |t: Tensor<4>| Tensor::<4>::from_data(t.to_data(), &plain);
            (
                inner(out),
                xt.grad(&grads).map(inner),
                inner(wt.grad(&grads).unwrap()),
                bt.grad(&grads)
                    .unwrap()
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap(),
            )
        };
        let (out, gx, gw, gb) = run(true);
        let (out_b, gx_b, gw_b, gb_b) = run(false);
        assert!(max_diff(out, out_b) < 1e-4, "{input:?}: forward");
        assert_eq!(gx.is_some(), x_grad);
        if let (Some(gx), Some(gx_b)) = (gx, gx_b) {
            assert!(max_diff(gx, gx_b) < 1e-4, "{input:?}: input gradient");
        }
        assert!(max_diff(gw, gw_b) < 1e-3, "{input:?}: weight gradient");
        assert!(max_abs_diff(&gb, &gb_b) < 1e-3, "{input:?}: bias gradient");
    }
}

#[test]
fn the_native_pools_equal_burns() {
    let device = Device::flex();
    for (input, k, s, p) in [
        ([2, 3, 95, 127], 3, 2, 0),
        ([1, 4, 17, 16], 3, 2, 1),
        ([1, 2, 12, 10], 2, 2, 0),
        ([1, 2, 9, 9], 3, 1, 1),
    ] {
        let x = Tensor::<4>::random(input, Distribution::Normal(0.0, 1.0), &device);
        let max_ours = max_pool2d(x.clone(), k, s, p);
        let max_burns = burn_max_pool2d(
            x.clone(),
            MaxPoolOptions::new([k; 2])
                .with_stride([s; 2])
                .with_padding([p; 2]),
        );
        assert_eq!(max_ours.dims(), max_burns.dims());
        assert_eq!(max_diff(max_ours, max_burns), 0.0, "{input:?} max");
        let avg_ours = avg_pool2d(x.clone(), k, s, p);
        let avg_burns = burn_avg_pool2d(
            x,
            AvgPoolOptions::new([k; 2])
                .with_stride([s; 2])
                .with_padding([p; 2])
                .with_count_include_pad(true),
        );
        assert!(max_diff(avg_ours, avg_burns) < 1e-6, "{input:?} avg");
    }
}

#[test]
fn the_native_channel_affine_equals_burns_in_place_or_not() {
    let device = Device::flex();
    let x = Tensor::<4>::random([2, 3, 5, 7], Distribution::Default, &device);
    let scale = Tensor::<1>::random([3], Distribution::Normal(0.0, 1.0), &device);
    let shift = Tensor::<1>::random([3], Distribution::Normal(0.0, 1.0), &device);
    let want =
        x.clone() * scale.clone().reshape([1, 3, 1, 1]) + shift.clone().reshape([1, 3, 1, 1]);
    for relu in [false, true] {
        let want = if relu {
            burn::tensor::activation::relu(want.clone())
        } else {
            want.clone()
        };
        // Shared (`x` is used again below): computed on a copy, `x` unchanged.
        let shared = channel_affine(x.clone(), scale.clone(), shift.clone(), relu);
        assert_eq!(max_diff(shared, want.clone()), 0.0);
        // Owned: in place.
        let owned = Tensor::<4>::from_data(x.to_data(), &device);
        let owned = channel_affine(owned, scale.clone(), shift.clone(), relu);
        assert_eq!(max_diff(owned, want), 0.0);
    }
    // A view (narrowed) is not updated in place.
    let view = x.clone().narrow(0, 1, 1);
    let y = channel_affine(view.clone(), scale.clone(), shift.clone(), false);
    assert_eq!(y.dims(), [1, 3, 5, 7]);
    assert_eq!(max_diff(view, x.narrow(0, 1, 1)), 0.0);
}

#[test]
fn the_activations_of_a_sum_equal_burns_and_leave_the_addend() {
    let device = Device::flex();
    let x = Tensor::<4>::random([2, 3, 5, 7], Distribution::Normal(0.0, 4.0), &device);
    let y = Tensor::<4>::random([2, 3, 5, 7], Distribution::Normal(0.0, 4.0), &device);
    let (x_before, y_before) = (x.to_data(), y.to_data());
    let sum = x.clone() + y.clone();
    let want_s = burn::tensor::activation::sigmoid(sum.clone());
    let want_t = burn::tensor::activation::tanh(sum);
    assert!(max_diff(sigmoid_of_sum(x.clone(), y.clone()), want_s) < 3e-7);
    assert!(max_diff(tanh_of_sum(x.clone(), y.clone()), want_t) < 3e-7);
    // The shared `x` (computed on a copy) and the addend are unchanged.
    assert_eq!(x.to_data(), x_before);
    assert_eq!(y.to_data(), y_before);
    // Shapes that differ take Burn's (broadcasting) operators.
    let row = Tensor::<4>::random([1, 3, 1, 1], Distribution::Default, &device);
    let want = burn::tensor::activation::sigmoid(x.clone() + row.clone());
    assert!(max_diff(sigmoid_of_sum(x, row), want) < 3e-7);
}

#[test]
fn the_native_linear_and_layer_norm_equal_burns() {
    let device = Device::flex();
    let x = Tensor::<2>::random([37, 24], Distribution::Normal(0.0, 2.0), &device);
    let w = Tensor::<2>::random([24, 40], Distribution::Default, &device);
    let b = Tensor::<1>::random([40], Distribution::Default, &device);
    let diff = |a: Tensor<2>, b: Tensor<2>| {
        let (a, b) = (a.into_data(), b.into_data());
        max_abs_diff(
            &a.try_to_vec::<f32>().unwrap(),
            &b.try_to_vec::<f32>().unwrap(),
        )
    };
    let want = x.clone().matmul(w.clone()) + b.clone().reshape([1, 40]);
    assert!(diff(linear(x.clone(), w.clone(), Some(b.clone())), want) < 1e-5);
    assert!(
        diff(
            linear(x.clone(), w.clone(), None),
            x.clone().matmul(w.clone())
        ) < 1e-5
    );
    // A transposed view is read as its values.
    let wt = Tensor::<2>::random([40, 24], Distribution::Default, &device);
    let want = x.clone().matmul(wt.clone().transpose());
    assert!(diff(linear(x.clone(), wt.transpose(), None), want) < 1e-5);

    let x = Tensor::<3>::random([2, 37, 24], Distribution::Normal(1.0, 3.0), &device);
    let (g, b) = (
        Tensor::<1>::random([24], Distribution::Default, &device),
        Tensor::<1>::random([24], Distribution::Default, &device),
    );
    let mean = x.clone().mean_dim(2);
    let centred = x.clone() - mean;
    let var = centred.clone().powi_scalar(2).mean_dim(2);
    let want = centred / (var + 1e-6).sqrt() * g.clone().reshape([1, 1, 24])
        + b.clone().reshape([1, 1, 24]);
    let got = layer_norm(x, g, b, 1e-6);
    let (got, want) = (got.into_data(), want.into_data());
    assert!(
        max_abs_diff(
            &got.try_to_vec::<f32>().unwrap(),
            &want.try_to_vec::<f32>().unwrap()
        ) < 1e-5
    );
}

#[test]
fn the_native_bilinear_upsampling_is_bit_identical_to_the_tensor_one() {
    let plain = Device::flex();
    let tracked = Device::flex().autodiff();
    for dims in [
        [2, 3, 5, 7],
        [1, 2, 1, 4],
        [1, 1, 3, 1],
        [1, 4, 16, 16],
        [1, 2, 3, 2],
        [1, 3, 9, 37],
    ] {
        let x = Tensor::<4>::random(dims, Distribution::Normal(0.0, 1.0), &plain);
        let ours = crate::layers::bilinear_up2(x.clone());
        let generic = crate::layers::bilinear_up2_tensor(x.clone());
        // Under autodiff too.
        let tracked = crate::layers::bilinear_up2(Tensor::from_data(x.into_data(), &tracked));
        let tracked = Tensor::<4>::from_data(tracked.into_data(), &plain);
        assert_eq!(max_diff(tracked, generic.clone()), 0.0, "{dims:?}");
        assert_eq!(ours.dims(), [dims[0], dims[1], 2 * dims[2], 2 * dims[3]]);
        assert_eq!(max_diff(ours, generic), 0.0, "{dims:?}");
    }
}

#[test]
fn the_native_partial_rescale_equals_burns() {
    let device = Device::flex();
    let raw = Tensor::<4>::random([2, 3, 4, 5], Distribution::Default, &device);
    let ratio = Tensor::<4>::random([2, 1, 4, 5], Distribution::Uniform(1.0, 3.0), &device);
    let update = Tensor::<4>::random([2, 1, 4, 5], Distribution::Default, &device).round();
    let bias = Tensor::<1>::random([3], Distribution::Default, &device);
    let want = (raw.clone() * ratio.clone() + bias.clone().reshape([1, 3, 1, 1])) * update.clone();
    let ours = partial_rescale(raw, ratio, bias, update);
    assert_eq!(max_diff(ours, want), 0.0);
}

#[test]
fn the_fused_relu_equals_relu_of_the_convolution() {
    let device = Device::flex();
    let x = Tensor::<4>::random([1, 4, 9, 11], Distribution::Default, &device);
    let w = Tensor::<4>::random([5, 4, 3, 3], Distribution::Normal(0.0, 1.0), &device);
    let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    let fused = conv2d_relu(x.clone(), w.clone(), None, options.clone());
    let plain = burn::tensor::activation::relu(conv2d(x, w, None, options));
    assert_eq!(max_diff(fused, plain), 0.0);
}

#[test]
fn the_native_splat_equals_the_tensor_splat_with_taps_outside_and_non_finite_flow() {
    let plain = Device::flex();
    let tracked = Device::flex().autodiff();
    let values = Tensor::<4>::random([2, 5, 13, 17], Distribution::Default, &plain);
    // Displacements up to 10 pixels: many taps leave the frame.
    let mut flow = Tensor::<4>::random([2, 2, 13, 17], Distribution::Uniform(-10.0, 10.0), &plain)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    flow[3] = f32::NAN;
    flow[40] = f32::INFINITY;
    let flow = Tensor::<4>::from_data(TensorData::new(flow, [2, 2, 13, 17]), &plain);
    assert!(native(&values) && native(&flow));
    let ours = crate::splat_sum(values.clone(), flow.clone());
    let generic = crate::splat::splat_sum_tensor(values.clone(), flow.clone());
    let err = max_diff(ours, generic.clone());
    assert!(err < 1e-5, "{err}");
    // Under autodiff too.
    let tracked = crate::splat_sum(
        Tensor::from_data(values.into_data(), &tracked),
        Tensor::from_data(flow.into_data(), &tracked),
    );
    let tracked = Tensor::<4>::from_data(tracked.into_data(), &plain);
    let err = max_diff(tracked, generic);
    assert!(err < 1e-5, "{err}");
}
