//! Gradients of the differentiable operators against central finite differences.

use burn::prelude::*;
use model::layers::{PMask, PartialConv};
use model::{splat_sum, tensor_from_vec, tensor_to_vec};

/// A deterministic pseudo-random sequence in [-1, 1).
fn noise(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// Checks d/dx of `f` at a few entries of `x` against central differences (f64 sums of f32).
fn check(
    name: &str,
    x: &[f32],
    shape: [usize; 4],
    grad: &[f32],
    f: &dyn Fn(Vec<f32>) -> f64,
    eps: f32,
) {
    let step = (x.len() / 7).max(1);
    for i in (0..x.len()).step_by(step) {
        let (mut up, mut down) = (x.to_vec(), x.to_vec());
        up[i] += eps;
        down[i] -= eps;
        let fd = (f(up) - f(down)) / (2.0 * eps as f64);
        let g = grad[i] as f64;
        assert!(
            (fd - g).abs() <= 2e-2 * fd.abs().max(g.abs()).max(1e-2),
            "{name}[{i}] of {shape:?}: analytic {g}, finite difference {fd}"
        );
    }
}

#[test]
fn splat_gradient_in_values_and_flow() {
    let device = Device::flex().autodiff();
    let shape = [1, 3, 6, 7];
    let n = shape.iter().product();
    let values = noise(n, 1);
    // Flows with fractional parts away from integers, some taps leaving the frame.
    let flow: Vec<f32> = noise(2 * 42, 2)
        .into_iter()
        .map(|v| 2.5 * v + 0.37)
        .collect();
    let weights = tensor_from_vec(noise(n, 3), shape, &device);
    let objective = |v: Vec<f32>, fl: Vec<f32>| -> f64 {
        let out = splat_sum(
            tensor_from_vec(v, shape, &device),
            tensor_from_vec(fl, [1, 2, 6, 7], &device),
        );
        tensor_to_vec((out * weights.clone()).sum().reshape([1, 1, 1, 1]))
            .iter()
            .map(|&x| x as f64)
            .sum()
    };
    let v = tensor_from_vec(values.clone(), shape, &device).require_grad();
    let fl = tensor_from_vec(flow.clone(), [1, 2, 6, 7], &device).require_grad();
    let loss = (splat_sum(v.clone(), fl.clone()) * weights.clone()).sum();
    let grads = loss.backward();
    let gv = tensor_to_vec(v.grad(&grads).expect("gradient in the values"));
    let gf = tensor_to_vec(fl.grad(&grads).expect("gradient in the flow"));
    check(
        "d/d values",
        &values,
        shape,
        &gv,
        &|x| objective(x, flow.clone()),
        1e-2,
    );
    check(
        "d/d flow",
        &flow,
        [1, 2, 6, 7],
        &gf,
        &|x| objective(values.clone(), x),
        1e-3,
    );
}

#[test]
fn partial_convolution_gradient_in_the_input() {
    let device = Device::flex().autodiff();
    let (c_in, c_out) = (4, 3);
    let shape = [1, c_in, 5, 6];
    let n = shape.iter().product();
    // A sparse input: the mask (x != 0) matters.
    let x: Vec<f32> = noise(n, 4)
        .into_iter()
        .map(|v| if v > 0.2 { 0.0 } else { v })
        .collect();
    let conv = {
        let w = tensor_from_vec(noise(c_out * c_in * 9, 5), [c_out, c_in, 3, 3], &device);
        let b = tensor_from_vec(noise(c_out, 6), [c_out], &device);
        PartialConv {
            conv: model::layers::Conv2d {
                weight: burn::module::Param::from_tensor(w),
                bias: Some(burn::module::Param::from_tensor(b)),
                spectral: None,
                padding: 1,
                stride: 1,
            },
        }
    };
    let weights = tensor_from_vec(noise(c_out * 30, 7), [1, c_out, 5, 6], &device);
    // The mask is a function of where x is non-zero: keep it fixed for the derivative.
    let mask = PMask::nonzero(&tensor_from_vec(x.clone(), shape, &device));
    let objective = |v: Vec<f32>| -> f64 {
        let (out, _) = conv.forward(tensor_from_vec(v, shape, &device), &mask);
        tensor_to_vec((out * weights.clone()).sum().reshape([1, 1, 1, 1]))[0] as f64
    };
    let xt = tensor_from_vec(x.clone(), shape, &device).require_grad();
    let (out, _) = conv.forward(xt.clone(), &mask);
    let grads = (out * weights.clone()).sum().backward();
    let g = tensor_to_vec(xt.grad(&grads).expect("gradient in the input"));
    check("pconv d/dx", &x, shape, &g, &objective, 1e-2);
}
