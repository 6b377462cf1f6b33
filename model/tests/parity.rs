//! Parity with the official test-mode forward pass.
//!
//! `../shared/fixtures/official/slr_v1_random_init.pth` is a checkpoint in the official format
//! (random weights, randomised BN statistics and spectral-norm vectors) and `parity/w64_*.npy`
//! the tensors its official forward produced (see the fixtures' README). Tolerance: max |diff|
//! <= 2e-4 and mean |diff| <= 1e-5 on values in [-1, 1]; the errors measured are printed.
//!
//! Two fixture files do not hold what the manifest says (checked numerically, to 8e-6):
//! `w64_t17_splatunit_output.npy` is the *total* splat `S = splat(aX, D_f) + splat((1-a)X, D_b)`
//! (the backward splat was accumulated in place into the forward call's output), not the forward
//! call alone; and `w64_t*_splat_sum.npy`, `*_wsum_Z.npy`, `*_wsum_A.npy` hold `f + 2b` (the
//! backward part counted twice). The features, alphas and frames downstream are consistent with
//! `S = f + b`, which is what the official `forward_flow` computes, so the unit test checks
//! `S = f + b` rebuilt from the unit input (`X = input / a`, `a = 1 - 17/60`) and the frame
//! tests skip the three capture-only tensors.
//!
//! `SLR_TEST_DEVICE=wgpu|cuda` runs the whole file on that backend (in a build with its
//! feature; `scripts/gpu-check.sh` does); there the tolerance is max |diff| <= 1e-3 (GPU
//! kernels sum in other orders and may use fused multiply-adds and faster transcendentals).

use std::path::{Path, PathBuf};

use burn::prelude::*;
use model::{Checkpoint, tensor_from_vec, tensor_to_vec};

mod common;
use common::{field_tensor, fixture_tensor as load, max_abs_diff};

struct Fixture {
    dir: PathBuf,
    ckpt: Checkpoint,
}

fn fixture() -> Option<Fixture> {
    let official = testkit::shared_for_test("fixtures/official")?;
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth"))
        .unwrap_or_else(|e| panic!("{e}"));
    Some(Fixture {
        dir: official.join("parity"),
        ckpt,
    })
}

/// The backend under test: `SLR_TEST_DEVICE` (default `cpu`).
fn test_device() -> Device {
    let name = std::env::var("SLR_TEST_DEVICE").unwrap_or_else(|_| "cpu".into());
    model::device_named(&name).unwrap_or_else(|e| panic!("SLR_TEST_DEVICE={name}: {e}"))
}

/// Whether the tests run on a GPU backend (the looser tolerance).
fn on_gpu() -> bool {
    std::env::var("SLR_TEST_DEVICE").is_ok_and(|d| d != "cpu")
}

/// Asserts parity and returns (max, mean) absolute difference.
fn check(name: &str, got: Tensor<4>, want: Tensor<4>) -> (f32, f32) {
    assert_eq!(got.dims(), want.dims(), "{name}: shape");
    let (g, w) = (tensor_to_vec(got), tensor_to_vec(want));
    let max = max_abs_diff(&g, &w);
    let mean = g
        .iter()
        .zip(&w)
        .map(|(a, b)| (a - b).abs() as f64)
        .sum::<f64>()
        / g.len() as f64;
    println!("{name}: max |diff| {max:.2e}, mean |diff| {mean:.2e}");
    let (max_tol, mean_tol) = if on_gpu() { (1e-3, 1e-4) } else { (2e-4, 1e-5) };
    assert!(
        max <= max_tol && mean <= mean_tol,
        "{name}: max {max:.3e}, mean {mean:.3e}"
    );
    (max, mean as f32)
}

#[test]
fn fluid_encoder_matches_the_official_blocks_w64() {
    let Some(f) = fixture() else { return };
    let device = test_device();
    let encoder = model::SlrConfig::official_v1()
        .load_weights(&f.ckpt, &device)
        .unwrap()
        .encoder;
    let image = load(&f.dir, "w64_I0.npy", &device);
    let blocks = encoder.forward_blocks(image.clone()).unwrap();
    for (i, out) in blocks.into_iter().enumerate() {
        check(
            &format!("encoder block {i}"),
            out,
            load(&f.dir, &format!("w64_enc_block{i}_out.npy"), &device),
        );
    }
    let enc = encoder.forward(image).unwrap();
    check(
        "features",
        enc.features,
        load(&f.dir, "w64_enc_features.npy", &device),
    );
    check("Z", enc.z, load(&f.dir, "w64_enc_Z.npy", &device));
    assert!(
        f.ckpt.unused("encoder.").is_empty(),
        "unused encoder keys: {:?}",
        f.ckpt.unused("encoder.")
    );
}

#[test]
fn splat_matches_the_official_softsplat() {
    let Some(f) = fixture() else { return };
    let device = test_device();
    // The unit input is a X with a = 1 - t/N at t = 17, N = 60.
    let a = 1.0 - 17.0 / 60.0f32;
    let input = load(&f.dir, "w64_t17_splatunit_input.npy", &device);
    let fwd = load(&f.dir, "w64_t17_disp_fwd.npy", &device);
    let bwd = load(&f.dir, "w64_t17_disp_bwd.npy", &device);
    let total =
        model::splat_sum(input.clone(), fwd) + model::splat_sum(input * ((1.0 - a) / a), bwd);
    check(
        "splat unit (forward + backward)",
        total,
        load(&f.dir, "w64_t17_splatunit_output.npy", &device),
    );
}

fn motion(dir: &Path, name: &str) -> sim::MotionField {
    sim::read_flow_npy(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// Encodes the fixture's I0 and renders the fixture frames, checking `names` at each frame.
/// A per-video fixture name and how to get it from the state.
type PerVideo<'a> = (&'a str, fn(&model::SlrState) -> Tensor<4>);

fn check_slr(prefix: &str, per_video: &[PerVideo], frame_names: &[&str]) {
    let Some(f) = fixture() else { return };
    let device = test_device();
    let slr = model::Slr::load(&f.ckpt, &device).unwrap();
    let state = slr
        .encode(load(&f.dir, &format!("{prefix}_I0.npy"), &device))
        .unwrap();
    for (name, get) in per_video {
        check(
            &format!("{prefix} {name}"),
            get(&state),
            load(&f.dir, &format!("{prefix}_{name}.npy"), &device),
        );
    }
    let m = motion(&f.dir, &format!("{prefix}_motion.npy"));
    let mut back = m.clone();
    back.scale(-1.0, -1.0);
    let n = 60;
    for t in [0usize, 1, 17, 59] {
        let fwd = field_tensor(&sim::euler_displacement(&m, t), &device);
        let bwd = field_tensor(&sim::euler_displacement(&back, n - t), &device);
        let frame = slr.render(&state, fwd, bwd, t, n);
        for name in frame_names {
            let got = match *name {
                "splat_sum" => frame.splat_sum.clone(),
                "splat_features" => frame.features.clone(),
                "warped_alpha_logit" => frame.alpha_logit.clone(),
                "decoder_raw" => frame.decoder_raw.clone(),
                "fluid_img" => frame.fluid.clone(),
                "refiner_logit" => frame.refiner_logit.clone(),
                "refined_alpha" => frame.alpha_f.clone(),
                "composite_alpha" => frame.composite_alpha.clone(),
                "pred" => frame.image.clone(),
                other => panic!("unknown fixture {other}"),
            };
            check(
                &format!("{prefix} t={t} {name}"),
                got,
                load(&f.dir, &format!("{prefix}_t{t}_{name}.npy"), &device),
            );
        }
    }
}

#[test]
fn slr_forward_matches_the_official_frames_w64() {
    check_slr(
        "w64",
        &[
            ("enc_Z_minus_max", |s| s.z.clone()),
            ("bg_raw", |s| s.bg_raw.clone()),
            ("bg_img", |s| s.background.clone()),
            ("alpha_enc_logits", |s| s.alpha_logits.clone()),
            ("A0", |s| s.a0.clone()),
        ],
        &[
            "splat_features",
            "warped_alpha_logit",
            "decoder_raw",
            "fluid_img",
            "refiner_logit",
            "refined_alpha",
            "composite_alpha",
            "pred",
        ],
    );
}

#[test]
fn slr_forward_matches_the_official_frames_w256() {
    check_slr(
        "w256",
        &[
            ("bg_img", |s| s.background.clone()),
            ("A0", |s| s.a0.clone()),
        ],
        &["refined_alpha", "composite_alpha", "pred"],
    );
}

#[test]
fn every_slr_key_is_used() {
    let Some(f) = fixture() else { return };
    model::Slr::load(&f.ckpt, &test_device()).unwrap();
    let unused: Vec<String> = f
        .ckpt
        .unused("")
        .into_iter()
        .filter(|k| !["min_z", "max_z", "discretized_zs"].contains(&k.as_str()))
        .collect();
    assert!(unused.is_empty(), "unused keys: {unused:?}");
}

#[test]
fn fluid_decoder_matches_the_official_blocks_w64_t17() {
    let Some(f) = fixture() else { return };
    let device = test_device();
    let decoder = model::SlrConfig::official_v1()
        .load_weights(&f.ckpt, &device)
        .unwrap()
        .projector;
    let features = load(&f.dir, "w64_t17_splat_features.npy", &device);
    for (i, out) in decoder.forward_blocks(features).into_iter().enumerate() {
        check(
            &format!("decoder block {i}"),
            out,
            load(&f.dir, &format!("w64_t17_dec_block{i}_out.npy"), &device),
        );
    }
}

#[test]
fn bilinear_x2_equals_pytorch_align_corners_false() {
    // Reference values: torch.nn.functional.interpolate(x, scale_factor=2, mode="bilinear",
    // align_corners=False) of x = [[0, 1, 4], [2, 3, 9]] (a 2x3 image), computed by hand from
    // PyTorch's rule src = (dst + 0.5) / 2 - 0.5, clamped at 0 and at the last pixel.
    let device = test_device();
    let x = tensor_from_vec(vec![0.0, 1.0, 4.0, 2.0, 3.0, 9.0], [1, 1, 2, 3], &device);
    let got = tensor_to_vec(model::layers::bilinear_up2(x));
    // Rows at src y = 0 (clamped), 0.25, 0.75, 1 (clamped); columns at src x = 0, 0.25, 0.75,
    // 1.25, 1.75, 2.
    let row = |r: [f32; 3]| {
        let c = |x: f32| {
            let (i, t) = (x.floor() as usize, x - x.floor());
            r[i] * (1.0 - t) + r[(i + 1).min(2)] * t
        };
        [0.0, 0.25, 0.75, 1.25, 1.75, 2.0].map(c)
    };
    let (r0, r1) = (row([0.0, 1.0, 4.0]), row([2.0, 3.0, 9.0]));
    let mut want = Vec::new();
    for ty in [0.0f32, 0.25, 0.75, 1.0] {
        want.extend((0..6).map(|k| r0[k] * (1.0 - ty) + r1[k] * ty));
    }
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 1e-6, "{got:?} vs {want:?}");
    }
}

#[test]
fn motion_translator_matches_the_official_net() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let dir = official.join("parity");
    let device = test_device();
    let ckpt = Checkpoint::open(&official.join("motion_random_init.pth")).unwrap();
    let net = model::MotionTranslator::load(&ckpt, &device).unwrap();
    assert!(
        ckpt.unused("motion_predictor.").is_empty(),
        "unused: {:?}",
        ckpt.unused("motion_predictor.")
    );
    let x = load(&dir, "motion_in_concat.npy", &device);
    let (flow, e) = net.forward_with_encoder(x).unwrap();
    check(
        "motion e2",
        e[1].clone(),
        load(&dir, "motion_e2.npy", &device),
    );
    check(
        "motion e8",
        e[7].clone(),
        load(&dir, "motion_e8.npy", &device),
    );
    check(
        "motion flow",
        flow,
        load(&dir, "motion_out_flow.npy", &device),
    );
}
