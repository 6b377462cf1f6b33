//! End-to-end tests of `slr animate` and `slr demo`: parity with the official frames through
//! the CLI, loop closure, output sizes, layers, formats and bad inputs.

mod common;

use common::{composite_error, err, example, fixture_image, ok, s};
use formats::npy::read_npy;

#[test]
fn checkpoint_frames_equal_the_official_frames_at_w64() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let image = fixture_image(&official, 64, tmp.path());
    let out = tmp.path().join("f.npy");
    let ckpt = official.join("slr_v1_random_init.pth");
    let flow = official.join("parity/w64_motion.npy");
    ok(
        &[
            "animate",
            "--image",
            s(&image),
            "--flow",
            s(&flow),
            "--checkpoint",
            s(&ckpt),
            "--size",
            "64",
            "--layers",
            "--out",
            s(&out),
        ],
        tmp.path(),
    );
    let frames = read_npy(&out).unwrap();
    assert_eq!(frames.shape, vec![60, 3, 64, 64]);
    let plane = 3 * 64 * 64;
    for t in [0, 1, 17, 59] {
        let reference = read_npy(&official.join(format!("parity/w64_t{t}_pred.npy"))).unwrap();
        let got = &frames.data[t * plane..(t + 1) * plane];
        let max = got
            .iter()
            .zip(&reference.data)
            .map(|(a, b)| (a - (b * 0.5 + 0.5)).abs())
            .fold(0.0, |m: f32, d| if d > m || d.is_nan() { d } else { m });
        assert!(max <= 1e-3, "t = {t}: max |diff| {max}");
    }
    // The layers composite back to the frames: frame = alpha fluid + (1 - alpha) background.
    let bg = read_npy(&tmp.path().join("f_background.npy")).unwrap();
    let fluid = read_npy(&tmp.path().join("f_fluid.npy")).unwrap();
    let alpha = read_npy(&tmp.path().join("f_alpha.npy")).unwrap();
    assert_eq!(alpha.shape, vec![60, 1, 64, 64]);
    let max = composite_error(
        &frames.data,
        &bg.data,
        &fluid.data,
        &alpha.data,
        60,
        64 * 64,
    );
    assert!(max < 1e-5, "layers composite to the frames within {max}");
}

#[test]
fn outputs_have_the_input_size_in_every_format() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // A small non-square photo with a flow of its size.
    let img = image::RgbImage::from_fn(40, 24, |x, y| {
        image::Rgb([(x * 6) as u8, (y * 10) as u8, 128])
    });
    img.save(d.join("p.png")).unwrap();
    let flow =
        sim::MotionField::from_fn(40, 24, |_, y| if y > 8 { [0.5, 0.1] } else { [0.0, 0.0] });
    sim::write_flo(&d.join("p.flo"), &flow).unwrap();
    ok(
        &[
            "animate", "--image", "p.png", "--flow", "p.flo", "--frames", "6", "--out", "a.npy",
        ],
        d,
    );
    let a = read_npy(&d.join("a.npy")).unwrap();
    assert_eq!(a.shape, vec![6, 3, 24, 40]);
    // The top rows do not move: every frame equals the photo there (the pixel renderer).
    for t in 0..6 {
        for y in 0..8 {
            for x in 0..40 {
                let v = a.data[t * 3 * 960 + y * 40 + x];
                assert!((v - img.get_pixel(x as u32, y as u32)[0] as f32 / 255.0).abs() < 1e-6);
            }
        }
    }
    // With --size the pixel renderer works at 32x32 and the frames come back at 40x24.
    ok(
        &[
            "animate", "--image", "p.png", "--flow", "p.flo", "--frames", "4", "--size", "32",
            "--out", "b.npy",
        ],
        d,
    );
    assert_eq!(
        read_npy(&d.join("b.npy")).unwrap().shape,
        vec![4, 3, 24, 40]
    );
    ok(
        &[
            "animate", "--image", "p.png", "--flow", "p.flo", "--frames", "5", "--out", "frames",
        ],
        d,
    );
    let pngs: Vec<_> = std::fs::read_dir(d.join("frames")).unwrap().collect();
    assert_eq!(pngs.len(), 5);
    let f0 = image::open(d.join("frames/000000.png")).unwrap();
    assert_eq!((f0.width(), f0.height()), (40, 24));
    ok(
        &[
            "animate", "--image", "p.png", "--flow", "p.flo", "--frames", "5", "--out", "a.gif",
        ],
        d,
    );
    let gif = image::open(d.join("a.gif")).unwrap();
    assert_eq!((gif.width(), gif.height()), (40, 24));
    ok(
        &[
            "animate", "--image", "p.png", "--flow", "p.flo", "--frames", "5", "--fps", "10",
            "--out", "a.mp4",
        ],
        d,
    );
    let v = data::Video::open(&d.join("a.mp4")).unwrap();
    assert_eq!(
        (v.info().width, v.info().height, v.info().frames),
        (40, 24, 5)
    );
    assert!((v.info().fps - 10.0).abs() < 1e-9);
    // Network output at another size than W: frames come back at 40x24.
    if let Some(official) = testkit::shared_for_test("fixtures/official") {
        let ckpt = official.join("slr_v1_random_init.pth");
        ok(
            &[
                "animate",
                "--image",
                "p.png",
                "--flow",
                "p.flo",
                "--checkpoint",
                s(&ckpt),
                "--size",
                "32",
                "--frames",
                "2",
                "--out",
                "c.npy",
            ],
            d,
        );
        assert_eq!(
            read_npy(&d.join("c.npy")).unwrap().shape,
            vec![2, 3, 24, 40]
        );
    }
}

#[test]
fn bad_inputs_are_one_line_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let img = image::RgbImage::from_pixel(16, 12, image::Rgb([90, 100, 110]));
    img.save(d.join("p.png")).unwrap();
    sim::write_flo(&d.join("p.flo"), &sim::MotionField::zeros(16, 12)).unwrap();
    sim::write_flo(&d.join("wrong.flo"), &sim::MotionField::zeros(15, 12)).unwrap();
    std::fs::write(d.join("junk.pth"), b"not a checkpoint").unwrap();
    err(
        &[
            "animate",
            "--image",
            "missing.png",
            "--flow",
            "p.flo",
            "--out",
            "a.npy",
        ],
        d,
        &["missing.png"],
    );
    err(
        &[
            "animate",
            "--image",
            "p.png",
            "--flow",
            "missing.flo",
            "--out",
            "a.npy",
        ],
        d,
        &["missing.flo"],
    );
    err(
        &[
            "animate",
            "--image",
            "p.png",
            "--flow",
            "wrong.flo",
            "--out",
            "a.npy",
        ],
        d,
        &["wrong.flo", "15x12", "16x12"],
    );
    image::GrayImage::from_pixel(10, 10, image::Luma([255]))
        .save(d.join("small_mask.png"))
        .unwrap();
    err(
        &[
            "animate",
            "--image",
            "p.png",
            "--flow",
            "p.flo",
            "--mask",
            "small_mask.png",
            "--out",
            "a.npy",
        ],
        d,
        &["small_mask.png", "10x10"],
    );
    err(
        &[
            "animate", "--image", "p.png", "--flow", "p.flo", "--frames", "0", "--out", "a.npy",
        ],
        d,
        &["--frames"],
    );
    err(
        &[
            "animate",
            "--image",
            "p.png",
            "--flow",
            "p.flo",
            "--out",
            "no/such/dir/a.npy",
        ],
        d,
        &["no/such/dir"],
    );
    err(
        &[
            "animate",
            "--image",
            "p.png",
            "--flow",
            "p.flo",
            "--checkpoint",
            "junk.pth",
            "--out",
            "a.npy",
        ],
        d,
        &["junk.pth"],
    );
    err(
        &[
            "animate",
            "--image",
            "p.png",
            "--flow",
            "p.flo",
            "--checkpoint",
            "none.pth",
            "--out",
            "a.npy",
        ],
        d,
        &["none.pth"],
    );
    let nan = sim::MotionField::from_fn(
        16,
        12,
        |x, _| if x == 3 { [f32::NAN, 0.0] } else { [0.0, 0.0] },
    );
    common::write_flo_unchecked(&d.join("nan.flo"), &nan);
    err(
        &[
            "animate", "--image", "p.png", "--flow", "nan.flo", "--out", "a.npy",
        ],
        d,
        &["nan.flo"],
    );
    assert!(!d.join("a.npy").exists());
}

#[test]
fn demo_writes_a_gif_and_an_mp4_that_move_inside_the_river_only() {
    let tmp = tempfile::tempdir().unwrap();
    let stdout = ok(&["demo", "--frames", "8"], tmp.path());
    assert!(
        stdout.contains("demo.mp4") && stdout.contains("demo.gif"),
        "{stdout}"
    );
    let v = data::Video::open(&tmp.path().join("demo.mp4")).unwrap();
    assert_eq!(
        (v.info().width, v.info().height, v.info().frames),
        (1024, 768, 8)
    );
    let frames = v.read_frames(&[0, 4]).unwrap();
    let mask = sim::Mask::load(&example("chenonceau_mask.png")).unwrap();
    let (mut inside, mut outside, mut n_in, mut n_out) = (0.0f64, 0.0f64, 0, 0);
    for y in 0..768 {
        for x in 0..1024 {
            let i = (y * 1024 + x) * 3;
            let d: f64 = (0..3)
                .map(|c| (frames[0].data[i + c] as f64 - frames[1].data[i + c] as f64).abs())
                .sum();
            if mask.get(x, y) {
                inside += d;
                n_in += 1;
            } else {
                outside += d;
                n_out += 1;
            }
        }
    }
    let (inside, outside) = (inside / n_in as f64, outside / n_out as f64);
    assert!(
        inside > 5.0 * outside && inside > 2.0,
        "mean change inside {inside}, outside {outside}"
    );
}
