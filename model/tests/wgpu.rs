//! The W = 64 parity case on the wgpu backend (software Vulkan in CI: Mesa's lavapipe), within
//! 1e-3 of the official forward: the per-video tensors and the frames at t in {0, 1, 17, 59}.
//! Built only with `--features wgpu`.
#![cfg(feature = "wgpu")]

use burn::prelude::*;
use model::{Checkpoint, tensor_to_vec};

mod common;
use common::{field_tensor, fixture_tensor as load, max_abs_diff};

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
    let Some(official) = data::shared_for_test("fixtures/official") else {
        return;
    };
    let dir = official.join("parity");
    let device = model::device_named("wgpu").unwrap_or_else(|e| panic!("{e}"));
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
