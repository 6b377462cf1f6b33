//! Times the parts of the SLR test-mode forward on the CPU backend (flex):
//! `cargo run -p model --example profile [--release] -- [W] [REPEATS] [ONLY]`
//! (ONLY: run only the parts whose label contains it).
//! Needs `../shared/fixtures/official` (or `SLR_SHARED`).

use std::time::Instant;

use burn::prelude::*;
use model::{Checkpoint, Slr, splat_sum, tensor_from_vec};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time<T>(label: &str, repeats: usize, mut f: impl FnMut() -> T) {
    if let Some(only) = std::env::args().nth(3)
        && !label.contains(&only)
    {
        return;
    }
    let mut v = Vec::new();
    for _ in 0..repeats {
        let t = Instant::now();
        std::hint::black_box(f());
        v.push(t.elapsed().as_secs_f64());
    }
    println!(
        "{label:<24} {:>9.1} ms (median of {repeats})",
        median(v) * 1e3
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let w: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(256);
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let official = testkit::shared_for_test("fixtures/official").expect("../shared missing");
    let device = Device::flex();
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let slr = Slr::load(&ckpt, &device).unwrap();
    let image: Vec<f32> = (0..3 * w * w)
        .map(|i| ((i * 7919) % 2001) as f32 / 1000.0 - 1.0)
        .collect();
    let image = tensor_from_vec(image, [1, 3, w, w], &device);
    let flow: Vec<f32> = (0..2 * w * w)
        .map(|i| ((i * 31) % 17) as f32 * 0.7 - 5.0)
        .collect();
    let flow = tensor_from_vec(flow, [1, 2, w, w], &device);

    time("encoder", repeats, || {
        slr.encoder.forward(image.clone()).unwrap().z.into_data()
    });
    time("net_bg", repeats, || {
        slr.net_bg.forward(image.clone()).into_data()
    });
    time("alpha_encoder", repeats, || {
        slr.net_alpha_encoder.forward(image.clone()).into_data()
    });
    time("encode (all)", repeats, || {
        slr.encode(image.clone()).unwrap().a0.into_data()
    });
    let state = slr.encode(image.clone()).unwrap();
    let values = Tensor::<4>::random([1, 67, w, w], burn::tensor::Distribution::Default, &device);
    time("splat_sum 67ch", repeats, || {
        splat_sum(values.clone(), flow.clone()).into_data()
    });
    let feats = state.features.clone();
    time("fluid decoder", repeats, || {
        slr.projector.forward(feats.clone()).into_data()
    });
    let with_alpha = Tensor::cat(vec![feats.clone(), state.alpha_f_logit.clone()], 1);
    time("alpha refiner", repeats, || {
        slr.net_alpha_decoder
            .forward(with_alpha.clone())
            .into_data()
    });
    time("render (all)", repeats, || {
        slr.render(&state, flow.clone(), flow.clone(), 17, 60)
            .image
            .into_data()
    });
    if let Some(weights) = testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors") {
        let lpips = model::LpipsAlex::load(&Checkpoint::open(&weights).unwrap(), &device).unwrap();
        let img = |seed: usize| {
            let v: Vec<f32> = (0..3 * 384 * 512)
                .map(|i| ((i * 7919 + seed) % 1000) as f32 / 500.0 - 1.0)
                .collect();
            tensor_from_vec(v, [1, 3, 384, 512], &device)
        };
        let (a, b) = (img(1), img(2));
        time("lpips pair 384x512", repeats * 5, || {
            lpips.forward(a.clone(), b.clone()).into_data()
        });
    }
    for n in [512usize, 2048] {
        let a = Tensor::<2>::random([n, n], burn::tensor::Distribution::Default, &device);
        let mut v = Vec::new();
        for _ in 0..repeats {
            let t = Instant::now();
            std::hint::black_box(a.clone().matmul(a.clone()).into_data());
            v.push(t.elapsed().as_secs_f64());
        }
        let m = median(v);
        println!(
            "matmul {n}^3              {:>9.1} ms  {:.1} GFLOP/s",
            m * 1e3,
            2.0 * (n * n * n) as f64 / m / 1e9
        );
    }
    // Single convolutions at the shapes of the networks.
    for (c_in, c_out, s) in [
        (64usize, 64usize, w),
        (64, 128, w / 2),
        (128, 128, w / 2),
        (128, 256, w / 4),
        (256, 256, w / 4),
    ] {
        let x = Tensor::<4>::random(
            [1, c_in, s, s],
            burn::tensor::Distribution::Default,
            &device,
        );
        let k = Tensor::<4>::random(
            [c_out, c_in, 3, 3],
            burn::tensor::Distribution::Default,
            &device,
        );
        let flops = 2.0 * (c_in * c_out * 9 * s * s) as f64;
        for (name, native) in [("burn", false), ("native", true)] {
            let mut v = Vec::new();
            for _ in 0..repeats {
                let t = Instant::now();
                let f = if native {
                    model::cpu::conv2d
                } else {
                    burn::tensor::module::conv2d
                };
                std::hint::black_box(
                    f(
                        x.clone(),
                        k.clone(),
                        None,
                        burn::tensor::ops::ConvOptions::new([1, 1], [1, 1], [1, 1], 1),
                    )
                    .into_data(),
                );
                v.push(t.elapsed().as_secs_f64());
            }
            let m = median(v);
            println!(
                "conv3x3 {c_in}->{c_out} @{s:<4} {name:<6} {:>9.1} ms  {:.1} GFLOP/s",
                m * 1e3,
                flops / m / 1e9
            );
        }
    }
}
