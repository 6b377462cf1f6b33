//! The CPU presets learn: on synthetic clips at W = 64 (four clips, the last held out), each of
//! `configs/cpu-{fluid,background,joint}.toml` lowers the held-out L1 of its eval-mode
//! prediction by at least 20% from its own initialisation (best checkpoint of the run), and the
//! joint stage decomposes: its composite
//! alpha is lower on the transparent shallows (ground-truth alpha 0.3 over the rocks) than on
//! the opaque fluid. `cpu-motion.toml` lowers the held-out end-point error by 20% at W = 256.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use data::SynthOptions;

mod common;
use model::{Checkpoint, Slr, tensor_from_vec, tensor_to_vec};
use train::{PerceptualNet, Stage, TrainConfig, TrainOptions};

/// The margin every preset must reach: final held-out loss <= 0.8 x the initial one.
const MARGIN: f64 = 0.8;

fn preset(name: &str) -> TrainConfig {
    let path = data::repo_root().join("configs").join(name);
    let mut cfg = TrainConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    if cfg.perceptual_net == PerceptualNet::Alex && testkit::shared_for_test("weights").is_none() {
        cfg.perceptual_net = PerceptualNet::None;
    }
    cfg
}

fn clips(dir: &Path, size: usize, clips: usize) -> PathBuf {
    let root = dir.join(format!("clips{size}"));
    let photo = image::RgbImage::from_fn(3 * size as u32 / 2, size as u32, |x, y| {
        let s = size as u32;
        image::Rgb([
            (x * 255 / (3 * s / 2)) as u8,
            (y * 255 / s) as u8,
            (((x / 8 + y / 8) % 2) * 120 + 60) as u8,
        ])
    });
    common::synth_clips(
        &photo,
        &root,
        &SynthOptions {
            clips,
            size,
            frames: 15,
            seed: 7,
            shallow_alpha: 0.3,
        },
    )
}

/// Trains `cfg` and returns the summary; with `margin`, asserts best <= margin x initial.
fn run(
    cfg: TrainConfig,
    root: &Path,
    out: &Path,
    init: Vec<PathBuf>,
    margin: Option<f64>,
) -> train::Summary {
    let summary = train::train(&TrainOptions {
        init,
        ..common::options(cfg, root, out)
    })
    .unwrap_or_else(|e| panic!("{e}"));
    // The run's best checkpoint (`checkpoints/best`, what a user keeps) against the
    // initialisation.
    let (before, last) = summary.validation;
    let best = summary.best_validation;
    println!(
        "{}: held-out loss {before:.4} -> best {best:.4} ({:.0}%), last {last:.4}",
        out.display(),
        100.0 * (best / before - 1.0)
    );
    assert!(best.is_finite() && last.is_finite());
    let Some(margin) = margin else {
        return summary;
    };
    assert!(
        best <= margin * before,
        "{}: held-out loss {before:.4} -> best {best:.4}, not 20% lower",
        out.display()
    );
    summary
}

/// Frame 0 of a synthetic clip as `[1, 3, W, W]` in [-1, 1].
fn frame0(dir: &Path, device: &Device) -> Tensor<4> {
    let img = image::open(dir.join("frames/000000.png"))
        .unwrap()
        .to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut v = vec![0.0; 3 * w * h];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            v[c * w * h + i] = p[c] as f32 / 127.5 - 1.0;
        }
    }
    tensor_from_vec(v, [1, 3, h, w], device)
}

#[test]
fn the_cpu_presets_lower_the_held_out_loss_and_the_joint_stage_decomposes() {
    let dir = tempfile::tempdir().unwrap();
    let root = clips(dir.path(), 64, 4);
    let fluid = run(
        preset("cpu-fluid.toml"),
        &root,
        &dir.path().join("fluid"),
        vec![],
        Some(MARGIN),
    );
    let bg = run(
        preset("cpu-background.toml"),
        &root,
        &dir.path().join("bg"),
        vec![],
        Some(MARGIN),
    );
    run(
        preset("cpu-joint.toml"),
        &root,
        &dir.path().join("joint"),
        vec![
            fluid.checkpoint.join("generator.safetensors"),
            bg.checkpoint.join("generator.safetensors"),
        ],
        Some(MARGIN),
    );
    // The decomposition on every clip (the held-out one included): composite alpha A0 of
    // frame 0 on the shallows (ground-truth alpha 0.3) against the opaque fluid (alpha 1).
    let device = Device::flex();
    let best = dir
        .path()
        .join("joint/checkpoints/best/generator.safetensors");
    let ckpt = Checkpoint::open(&best).unwrap();
    let slr = Slr::load(&ckpt, &device).unwrap();
    let (mut shallow, mut opaque) = ((0.0, 0usize), (0.0, 0usize));
    for k in 0..4 {
        let clip = root.join(format!("synth_{k:04}"));
        let gt = formats::npy::read_npy(&clip.join("alpha.npy"))
            .unwrap()
            .data;
        let a0 = tensor_to_vec(slr.encode(frame0(&clip, &device)).unwrap().a0);
        for (a, g) in a0.iter().zip(&gt) {
            if (g - 0.3).abs() < 0.05 {
                shallow = (shallow.0 + *a as f64, shallow.1 + 1);
            } else if *g > 0.99 {
                opaque = (opaque.0 + *a as f64, opaque.1 + 1);
            }
        }
    }
    let (s, o) = (
        shallow.0 / shallow.1.max(1) as f64,
        opaque.0 / opaque.1.max(1) as f64,
    );
    println!("composite alpha: shallows {s:.3}, opaque fluid {o:.3}");
    assert!(shallow.1 > 0 && opaque.1 > 0);
    assert!(s < o, "shallows {s:.3} vs opaque {o:.3}");
}

#[test]
fn the_cpu_motion_preset_lowers_the_held_out_end_point_error() {
    let dir = tempfile::tempdir().unwrap();
    let root = clips(dir.path(), 256, 3);
    let cfg = preset("cpu-motion.toml");
    assert_eq!(cfg.stage, Stage::Motion);
    run(cfg, &root, &dir.path().join("motion"), vec![], Some(MARGIN));
}
