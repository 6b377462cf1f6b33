//! The animation library: W = 256 frames equal the official ones, loops close, the pixel
//! renderer keeps the outside of the mask static.

use burn::prelude::*;
use formats::npy::read_npy;
use infer::{AnimateOptions, Renderer, Still, animate};

fn fixture_still(official: &std::path::Path, w: usize) -> Still {
    let i0 = read_npy(&official.join(format!("parity/w{w}_I0.npy"))).unwrap();
    Still {
        width: w,
        height: w,
        rgb: i0.data.iter().map(|v| v * 0.5 + 0.5).collect(),
        quantized: false,
    }
}

fn motion(official: &std::path::Path, w: usize) -> sim::MotionField {
    let m = read_npy(&official.join(format!("parity/w{w}_motion.npy"))).unwrap();
    sim::MotionField::from_planar(w, w, m.data).unwrap()
}

#[test]
fn w256_frames_equal_the_official_frames() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let device = Device::flex();
    let ckpt = model::Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let renderer = Renderer::Network(model::Generator::load(&ckpt, &device).unwrap());
    let opts = AnimateOptions {
        size: Some(256),
        frames: 60,
        ..Default::default()
    };
    let still = fixture_still(&official, 256);
    let mut checked = 0;
    animate(
        &renderer,
        &still,
        &motion(&official, 256),
        None,
        &opts,
        [0, 1, 17, 59],
        &device,
        |f| {
            let reference =
                read_npy(&official.join(format!("parity/w256_t{}_pred.npy", f.index))).unwrap();
            let (mut max, mut sum) = (0.0f32, 0.0f64);
            for (a, b) in f.image.iter().zip(&reference.data) {
                let d = (a - (b * 0.5 + 0.5)).abs();
                max = max.max(d);
                sum += d as f64;
            }
            let mean = sum / f.image.len() as f64;
            assert!(
                max <= 1e-3 && mean <= 1e-5,
                "t = {}: max {max}, mean {mean}",
                f.index
            );
            checked += 1;
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(checked, 4);
}

#[test]
fn the_loop_closes() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let device = Device::flex();
    let ckpt = model::Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let renderer = Renderer::Network(model::Generator::load(&ckpt, &device).unwrap());
    let n = 60;
    let opts = AnimateOptions {
        size: Some(64),
        frames: n,
        ..Default::default()
    };
    let mut frames = Vec::new();
    animate(
        &renderer,
        &fixture_still(&official, 64),
        &motion(&official, 64),
        None,
        &opts,
        [0, n / 2, n],
        &device,
        |f| {
            frames.push(f.image);
            Ok(())
        },
    )
    .unwrap();
    let diff = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs() as f64)
            .sum::<f64>()
            / a.len() as f64
    };
    // Frame N vs frame 0: the official blend weights are clamped to [1/600, 599/600], so the
    // two differ by a sliver; the middle of the loop differs far more.
    let (closing, middle) = (diff(&frames[0], &frames[2]), diff(&frames[0], &frames[1]));
    assert!(
        closing < 0.01 && closing < 0.2 * middle,
        "frame N vs 0: {closing}, frame N/2 vs 0: {middle}"
    );
    // The pixel renderer closes exactly and keeps the outside of the mask static.
    let still = fixture_still(&official, 64);
    let mask = sim::Mask::from_fn(64, 64, |_, y| y >= 32);
    let mut px = Vec::new();
    animate(
        &Renderer::Pixel,
        &still,
        &motion(&official, 64),
        Some(&mask),
        &AnimateOptions {
            frames: n,
            ..Default::default()
        },
        [0, 20, n],
        &device,
        |f| {
            px.push(f.image);
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(px[0], still.rgb);
    assert_eq!(px[2], still.rgb);
    for c in 0..3 {
        for i in 0..32 * 64 {
            assert_eq!(px[1][c * 4096 + i], still.rgb[c * 4096 + i]);
        }
    }
    assert!(diff(&px[1], &still.rgb) > 0.0);
}
