//! Adam against PyTorch's update rule, step by step.

use burn::optim::GradientsParams;
use burn::prelude::*;
use model::layers::Conv2d;
use model::{Checkpoint, tensor_from_vec, tensor_to_vec};
use train::Adam;

#[test]
fn adam_follows_torch_optim_adam() {
    let device = Device::flex().autodiff();
    let ckpt = Checkpoint::fresh(3, None);
    let mut conv = Conv2d::load_plain(&ckpt, "c", [2, 1, 1], 0, &device).unwrap();
    let x = tensor_from_vec(vec![1.0, -2.0, 0.5, 3.0], [1, 2, 1, 2], &device);
    let (b1, b2, eps, lr) = (0.5f64, 0.9f64, 1e-8f64, 0.01f64);
    let mut adam = Adam::new((b1, b2), eps);
    // Reference in f64: loss = sum(conv(x)^2) = sum_p (w . x_p + b)^2.
    let mut w: Vec<f64> = tensor_to_vec(conv.weight.val())
        .iter()
        .map(|&v| v as f64)
        .collect();
    let mut b = tensor_to_vec(conv.bias.as_ref().unwrap().val())[0] as f64;
    let (mut m, mut v) = (vec![0.0; 3], vec![0.0; 3]);
    let xs = [[1.0, 0.5], [-2.0, 3.0]];
    for t in 1..=5 {
        let y = conv.forward(x.clone());
        let grads = GradientsParams::from_grads(y.powi_scalar(2).sum().backward(), &conv);
        conv = adam.step(conv, &grads, lr);
        let mut g = [0.0f64; 3];
        for xp in &xs {
            let out = w[0] * xp[0] + w[1] * xp[1] + b;
            g[0] += 2.0 * out * xp[0];
            g[1] += 2.0 * out * xp[1];
            g[2] += 2.0 * out;
        }
        let mut params = [w[0], w[1], b];
        for i in 0..3 {
            m[i] = b1 * m[i] + (1.0 - b1) * g[i];
            v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
            let mh = m[i] / (1.0 - b1.powi(t));
            let vh = v[i] / (1.0 - b2.powi(t));
            params[i] -= lr * mh / (vh.sqrt() + eps);
        }
        (w[0], w[1], b) = (params[0], params[1], params[2]);
        let got_w = tensor_to_vec(conv.weight.val());
        let got_b = tensor_to_vec(conv.bias.as_ref().unwrap().val())[0];
        assert!(
            (got_w[0] as f64 - w[0]).abs() < 1e-6 && (got_w[1] as f64 - w[1]).abs() < 1e-6,
            "step {t}: {got_w:?} vs {w:?}"
        );
        assert!(
            (got_b as f64 - b).abs() < 1e-6,
            "step {t}: bias {got_b} vs {b}"
        );
    }
}
