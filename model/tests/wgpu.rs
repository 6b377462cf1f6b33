//! The W = 64 parity case on the wgpu backend (software Vulkan in CI: Mesa's lavapipe), within
//! 1e-3 of the official forward: the per-video tensors and the frames at t in {0, 1, 17, 59}.
//! Built only with `--features wgpu`.
#![cfg(feature = "wgpu")]

use burn::prelude::*;
use model::{Checkpoint, tensor_to_vec};

mod common;
use common::{field_tensor, fixture_tensor as load, max_abs_diff, rel, triplet};

/// The wgpu device, or `None` (a skip) when there is no usable adapter and `SLR_ALLOW_SKIP`
/// is set; without that variable a missing Vulkan driver is a failure, not a pass.
fn wgpu_device() -> Option<Device> {
    match model::device_named("wgpu") {
        Ok(d) => Some(d),
        Err(e) if testkit::skips_allowed() => {
            eprintln!("skipping (SLR_ALLOW_SKIP): {e}");
            None
        }
        Err(e) => panic!("{e} (install mesa-vulkan-drivers, or set SLR_ALLOW_SKIP=1 to skip)"),
    }
}

fn max_diff(name: &str, got: Tensor<4>, want: Tensor<4>) -> f32 {
    assert_eq!(got.dims(), want.dims(), "{name}: shape");
    let (g, w) = (tensor_to_vec(got), tensor_to_vec(want));
    let max = max_abs_diff(&g, &w);
    println!("wgpu {name}: max |diff| {max:.2e}");
    assert!(max <= 1e-3, "{name}: max |diff| {max:.3e} > 1e-3");
    max
}

#[test]
fn slr_forward_on_wgpu_matches_the_official_frames_w64() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let dir = official.join("parity");
    let Some(device) = wgpu_device() else {
        return;
    };
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let slr = model::Slr::load(&ckpt, &device).unwrap();
    let state = slr.encode(load(&dir, "w64_I0.npy", &device)).unwrap();
    max_diff(
        "Z - max Z",
        state.z.clone(),
        load(&dir, "w64_enc_Z_minus_max.npy", &device),
    );
    max_diff(
        "background",
        state.background.clone(),
        load(&dir, "w64_bg_img.npy", &device),
    );
    max_diff("A0", state.a0.clone(), load(&dir, "w64_A0.npy", &device));
    let m = sim::read_flow_npy(&dir.join("w64_motion.npy")).unwrap();
    let mut back = m.clone();
    back.scale(-1.0, -1.0);
    let n = 60;
    for t in [0usize, 1, 17, 59] {
        let fwd = field_tensor(&sim::euler_displacement(&m, t), &device);
        let bwd = field_tensor(&sim::euler_displacement(&back, n - t), &device);
        let frame = slr.render(&state, fwd, bwd, t, n);
        max_diff(
            &format!("t={t} frame"),
            frame.image,
            load(&dir, &format!("w64_t{t}_pred.npy"), &device),
        );
    }
}

/// The stage-3 training forward (all five networks, splats, NoiseBN batch statistics,
/// spectral-norm power iteration) and the 2-scale discriminator with its hinge loss,
/// backpropagated on wgpu: every backward operator exists there and the gradients equal the
/// CPU's (flex under autodiff, the native convolution backward).
#[test]
fn training_gradients_on_wgpu_equal_the_cpus() {
    let w = 16;
    let run = |device: &Device| {
        model::noise::reseed(1, false);
        let slr = model::Slr::load(&Checkpoint::fresh(17, None), device).unwrap();
        let d = model::Discriminator::load(&Checkpoint::fresh(19, None), device).unwrap();
        let x = triplet(device, w);
        let out = slr.forward_train(&x).unwrap();
        let loss = (out.image.clone() - x.end.clone()).abs().mean()
            + out.composite_alpha0.clone().mean()
            + out.refined_alpha_logit.clone().mean()
            + model::hinge_generator_loss(&d.forward(out.image.clone()));
        let grads = loss.clone().backward();
        let mut values = vec![tensor_to_vec(loss)];
        for weight in [
            slr.encoder.gblocks[0].conv_a.weight.val(),
            slr.net_bg.eblocks[0].conv_a.weight.val(),
            slr.net_alpha_encoder.gblocks[0].conv_a.weight.val(),
            slr.projector.eblocks[0].conv_a.conv.weight.val(),
            slr.net_alpha_decoder.eblocks[0].conv_a.conv.weight.val(),
            d.scales[0].convs[1].weight.val(),
        ] {
            values.push(tensor_to_vec(weight.grad(&grads).expect("a gradient")));
        }
        values
    };
    let cpu = run(&Device::flex().autodiff());
    // The wgpu runtime initialises once per process; asking again (this test runs beside the
    // parity test) gives the same device.
    let Some(wgpu) = wgpu_device() else {
        return;
    };
    assert_eq!(model::device_named("wgpu").unwrap(), wgpu);
    let gpu = run(&wgpu.autodiff());
    let names = [
        "loss",
        "encoder",
        "net_bg",
        "alpha encoder",
        "projector",
        "alpha refiner",
        "netD",
    ];
    for ((name, c), g) in names.iter().zip(&cpu).zip(&gpu) {
        let norm = |v: &mut dyn Iterator<Item = f32>| v.map(|x| x * x).sum::<f32>().sqrt();
        let rel = norm(&mut c.iter().zip(g).map(|(a, b)| a - b)) / norm(&mut c.iter().copied());
        println!(
            "wgpu training {name}: max |diff| {:.2e}, relative L2 {rel:.2e}",
            max_abs_diff(c, g)
        );
        // The encoder's gradient includes Z's, through `Z - max Z` and the weight sums, which
        // is ill-conditioned where only a few small taps land (measured 3.2e-3 here, the same
        // with Burn's CPU convolutions); every other tensor agrees to ~1e-5.
        let tolerance = if *name == "encoder" { 2e-2 } else { 1e-3 };
        assert!(rel <= tolerance, "{name}: relative L2 difference {rel:.3e}");
    }
}

#[test]
fn depth_and_flow_on_wgpu_match_the_references() {
    let (Some(depth), Some(flow)) = (
        testkit::shared_for_test("fixtures/depth"),
        testkit::shared_for_test("fixtures/flow"),
    ) else {
        return;
    };
    let Some(device) = wgpu_device() else {
        return;
    };
    let net = model::depth::DepthAnything::open(&depth, &device).unwrap();
    let pixels = common::npy(&depth, "pixel_values.npy");
    let x = model::tensor_from_vec(pixels.data, [1, 3, 182, 238], &device);
    let got = tensor_to_vec(net.forward(x));
    let e = rel(&got, &common::npy(&depth, "predicted_depth.npy").data);
    println!("wgpu depth: {e:.2e} of the largest value");
    assert!(e <= 1e-4, "depth: {e}");
    let raft = model::flow::Raft::open(&flow.join("raft_large_random_init.pth"), &device).unwrap();
    let image = |name: &str| {
        model::tensor_from_vec(common::npy(&flow, name).data, [1, 3, 176, 320], &device)
    };
    let flows = raft.forward(image("image1.npy"), image("image2.npy"), 2);
    let got = tensor_to_vec(flows[1].clone());
    let e = rel(&got, &common::npy(&flow, "flow_update2.npy").data);
    println!("wgpu flow after 2 updates: {e:.2e} of the largest value");
    assert!(e <= 1e-3, "flow: {e}");
}
