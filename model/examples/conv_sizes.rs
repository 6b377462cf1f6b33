//! Times the native 3x3 stride-1 convolution (inference forward) at the sizes where the
//! Winograd thresholds were chosen: `cargo run --release -p model --example conv_sizes --
//! [C_IN,C_OUT,H,W;...]`. Run it once as is and once with `SLR_CPU_KERNELS=winograd2`
//! (F(2x2, 3x3) everywhere) to see where F(4x4, 3x3) pays on a machine.

use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use burn::tensor::ops::ConvOptions;

/// `(C_in, C_out, H, W)` of the default list: the small images where F(2x2, 3x3) wins (the
/// LPIPS AlexNet's deep layers among them) and the larger ones where F(4x4, 3x3) does.
const SIZES: &str = "384,256,15,15;384,256,23,31;256,256,32,32;256,256,48,48;256,256,64,64;\
                     128,128,24,24;128,128,64,64;64,64,16,16;64,64,64,64;64,64,256,256";

fn main() {
    let list = std::env::args().nth(1).unwrap_or_else(|| SIZES.to_string());
    let device = Device::flex();
    for item in list.split(';').filter(|s| !s.trim().is_empty()) {
        let v: Vec<usize> = item
            .split(',')
            .map(|x| x.trim().parse().expect("C_IN,C_OUT,H,W"))
            .collect();
        let [c_in, c_out, h, w] = v[..] else {
            panic!("{item}: expected C_IN,C_OUT,H,W");
        };
        let uniform = Distribution::Uniform(-1.0, 1.0);
        let x = Tensor::<4>::random([1, c_in, h, w], uniform, &device);
        let k = Tensor::<4>::random([c_out, c_in, 3, 3], uniform, &device);
        let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        let mut secs: Vec<f64> = (0..15)
            .map(|_| {
                let t = Instant::now();
                let y = model::cpu::conv2d(x.clone(), k.clone(), None, options.clone());
                std::hint::black_box(y.into_data());
                t.elapsed().as_secs_f64()
            })
            .collect();
        secs.sort_by(f64::total_cmp);
        let median = secs[secs.len() / 2];
        let flops = 2.0 * (c_in * c_out * 9 * h * w) as f64;
        println!(
            "{c_in:>4}->{c_out:<4} @{h}x{w:<4} {:>9.3} ms  {:>6.1} GFLOP/s (direct count)",
            median * 1e3,
            flops / median / 1e9
        );
    }
}
