//! Times the parts of one SLR training step (stage 3) on the CPU backend under autodiff:
//! `cargo run -p model --release --example train_profile -- [W] [REPEATS] [ONLY]`
//! (ONLY: run only the parts whose label contains it). Each part is timed as its
//! training-mode forward alone and as forward + backward of the sum of its output.
//! Needs `../shared/fixtures/official` (and `../shared/weights` for the AlexNet rows).

use std::time::Instant;

use burn::prelude::*;
use model::{
    Checkpoint, Discriminator, LpipsAlex, PERCEPTUAL_WEIGHTS, Slr, Triplet, hinge_generator_loss,
    perceptual_distance, splat_sum, tensor_from_vec,
};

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
        "{label:<32} {:>9.1} ms (median of {repeats})",
        median(v) * 1e3
    );
}

fn sum(x: Tensor<4>) -> Tensor<1> {
    x.sum()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let w: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(256);
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let official = testkit::shared_for_test("fixtures/official").expect("../shared missing");
    let device = Device::flex().autodiff();
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let slr = Slr::load(&ckpt, &device).unwrap();
    let disc = Discriminator::load(&Checkpoint::fresh(1, None), &device).unwrap();
    let img = |seed: usize| {
        let v: Vec<f32> = (0..3 * w * w)
            .map(|i| (((i + seed) * 7919) % 2001) as f32 / 1000.0 - 1.0)
            .collect();
        tensor_from_vec(v, [1, 3, w, w], &device)
    };
    let flow = |seed: usize| {
        let v: Vec<f32> = (0..2 * w * w)
            .map(|i| (((i + seed) * 31) % 17) as f32 * 0.7 - 5.0)
            .collect();
        tensor_from_vec(v, [1, 2, w, w], &device)
    };
    let x = Triplet {
        start: img(0),
        end: img(5),
        disp_fwd: flow(0),
        disp_bwd: flow(3),
        index: vec![[0, 10, 40]],
    };
    let image = x.start.clone();

    for (c_in, c_out, s) in [(64usize, 64usize, w), (128, 128, w), (256, 256, w / 4)] {
        let x: Vec<f32> = (0..c_in * s * s).map(|i| (i % 97) as f32 * 0.01).collect();
        let g: Vec<f32> = (0..c_out * s * s).map(|i| (i % 89) as f32 * 0.01).collect();
        let k: Vec<f32> = (0..c_out * c_in * 9)
            .map(|i| (i % 83) as f32 * 0.01)
            .collect();
        let shape = model::cpu::ConvShape {
            input: [1, c_in, s, s],
            c_out,
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1, 1],
            dilation: [1, 1],
        };
        let flops = 2.0 * (c_in * c_out * 9 * s * s) as f64;
        let t = Instant::now();
        let reps = 3;
        for _ in 0..reps {
            std::hint::black_box(model::cpu::conv2d_weight_grad(&x, &g, &shape));
        }
        let secs = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "weight grad {c_in}->{c_out} @{s:<4}        {:>9.1} ms  {:.1} GFLOP/s",
            secs * 1e3,
            flops / secs / 1e9
        );
        let t = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(model::cpu::conv2d_input_grad(&g, &k, &shape));
        }
        let secs = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "input grad {c_in}->{c_out} @{s:<4}         {:>9.1} ms  {:.1} GFLOP/s",
            secs * 1e3,
            flops / secs / 1e9
        );
    }
    time("encoder fwd", repeats, || {
        slr.encoder.forward(image.clone()).unwrap().z.into_data()
    });
    time("encoder fwd+bwd", repeats, || {
        let e = slr.encoder.forward(image.clone()).unwrap();
        (sum(e.features) + sum(e.z)).backward()
    });
    time("net_bg fwd", repeats, || {
        slr.net_bg.forward(image.clone()).into_data()
    });
    time("net_bg fwd+bwd", repeats, || {
        sum(slr.net_bg.forward(image.clone())).backward()
    });
    time("alpha_encoder fwd", repeats, || {
        slr.net_alpha_encoder.forward(image.clone()).into_data()
    });
    time("alpha_encoder fwd+bwd", repeats, || {
        sum(slr.net_alpha_encoder.forward(image.clone())).backward()
    });
    let leaf = |c: usize| {
        Tensor::<4>::random(
            [1, c, w, w],
            burn::tensor::Distribution::Uniform(-1.0, 1.0),
            &device,
        )
        .require_grad()
    };
    let feats = leaf(67);
    time("splat_sum 67ch fwd+bwd", repeats, || {
        sum(splat_sum(feats.clone(), x.disp_fwd.clone())).backward()
    });
    let f64c = leaf(64);
    time("fluid decoder fwd", repeats, || {
        slr.projector.forward(f64c.clone()).into_data()
    });
    time("fluid decoder fwd+bwd", repeats, || {
        sum(slr.projector.forward(f64c.clone())).backward()
    });
    let f65 = leaf(65);
    time("alpha refiner fwd+bwd", repeats, || {
        sum(slr.net_alpha_decoder.forward(f65.clone())).backward()
    });
    time("forward_train", repeats, || {
        slr.forward_train(&x).unwrap().image.into_data()
    });
    time("forward_train + bwd", repeats, || {
        sum(slr.forward_train(&x).unwrap().image).backward()
    });
    let pred = img(9).require_grad();
    let target = img(11);
    time("disc fwd fake+real", repeats, || {
        let (f, r) = disc.discriminate(pred.clone(), target.clone());
        (f.len(), r.len())
    });
    time("disc G loss fwd+bwd", repeats, || {
        hinge_generator_loss(&disc.forward(pred.clone())).backward()
    });
    let frozen = disc.clone().no_grad();
    time("disc(no_grad) G loss fwd+bwd", repeats, || {
        hinge_generator_loss(&frozen.forward(pred.clone())).backward()
    });
    let vgg = model::Vgg19::random(7, &device).unwrap().no_grad();
    let vgg_weights = model::PerceptualConfig::official();
    time("vgg19 target fwd (untracked)", repeats, || {
        vgg.forward(target.clone().detach())
            .pop()
            .unwrap()
            .into_data()
    });
    time("vgg19 perceptual fwd+bwd", repeats, || {
        let p = vgg.forward(pred.clone());
        let t = vgg.forward(target.clone().detach());
        vgg_weights.distance(&p, &t).backward()
    });
    if let Some(path) = testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors") {
        let alex = LpipsAlex::load(&Checkpoint::open(&path).unwrap(), &device)
            .unwrap()
            .no_grad();
        time("alex perceptual fwd+bwd", repeats, || {
            let p = alex.taps(pred.clone());
            let t = alex.taps(target.clone());
            perceptual_distance(&p, &t, &PERCEPTUAL_WEIGHTS).backward()
        });
    }
}
