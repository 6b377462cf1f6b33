//! End-to-end tests of `slr motion`: the built binary on the bundled example and on broken
//! inputs, in a temporary folder.

use std::path::Path;

mod common;

use common::{example, s, slr};
use sim::{Mask, MotionField, read_flow};

/// The example's inputs as arguments, with `out` as output.
fn example_args(out: &Path) -> Vec<String> {
    vec![
        "motion".into(),
        "--image".into(),
        s(&example("chenonceau.jpg")).into(),
        "--mask".into(),
        s(&example("chenonceau_mask.png")).into(),
        "--obstacles".into(),
        s(&example("chenonceau_obstacles.png")).into(),
        "--hints".into(),
        s(&example("chenonceau_hints.json")).into(),
        "--out".into(),
        s(out).into(),
    ]
}

fn run_ok(args: &[String], dir: &Path) -> String {
    common::ok(&args.iter().map(String::as_str).collect::<Vec<_>>(), dir)
}

/// Runs and expects exit code 1 with a one-line error mentioning every string of `needles`.
fn run_err(args: &[String], dir: &Path, needles: &[&str]) {
    common::err(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        dir,
        needles,
    )
}

fn check_zero_outside(flow: &MotionField, mask: &Mask, obstacles: &Mask) {
    for y in 0..flow.height() {
        for x in 0..flow.width() {
            let [u, v] = flow.get(x, y);
            assert!(u.is_finite() && v.is_finite(), "non-finite at ({x}, {y})");
            if !mask.get(x, y) || obstacles.get(x, y) {
                assert_eq!([u, v], [0.0, 0.0], "motion outside the fluid at ({x}, {y})");
            }
        }
    }
}

#[test]
fn surface_simulation_on_the_example() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("motion.flo");
    let viz = dir.path().join("motion.png");
    let mut args = example_args(&out);
    args.extend(["--sim", "surface", "--viz", s(&viz)].map(String::from));
    let stdout = run_ok(&args, dir.path());
    assert!(stdout.contains("motion.flo"), "{stdout}");
    let flow = read_flow(&out).unwrap();
    assert_eq!((flow.width(), flow.height()), (1024, 768));
    let mask = Mask::load(&example("chenonceau_mask.png")).unwrap();
    let obstacles = Mask::load(&example("chenonceau_obstacles.png")).unwrap();
    check_zero_outside(&flow, &mask, &obstacles);
    let fluid = mask.minus(&obstacles);
    let mean = flow.mean_speed(Some(&fluid));
    assert!(mean > 0.5 && mean < 3.0, "mean speed {mean}");
    // The hints point to the lower left: so does the bulk of the water.
    let (mut su, mut sv) = (0.0f64, 0.0f64);
    for (i, &f) in fluid.as_slice().iter().enumerate() {
        if f {
            let [u, v] = flow.get(i % 1024, i / 1024);
            su += u as f64;
            sv += v as f64;
        }
    }
    assert!(su < 0.0 && sv > 0.0, "mean direction ({su}, {sv})");
    let img = image::open(&viz).unwrap();
    assert_eq!((img.width(), img.height()), (1024, 768));
}

#[test]
fn every_simulation_at_a_working_size_writes_npy() {
    let dir = tempfile::tempdir().unwrap();
    for sim in ["none", "2d", "surface"] {
        let out = dir.path().join(format!("m_{sim}.npy"));
        let mut args = example_args(&out);
        args.extend(["--sim", sim, "--size", "128", "--steps", "10"].map(String::from));
        run_ok(&args, dir.path());
        let flow = read_flow(&out).unwrap();
        assert_eq!((flow.width(), flow.height()), (128, 128), "{sim}");
        let mask = Mask::load(&example("chenonceau_mask.png"))
            .unwrap()
            .resize_nearest(128, 128);
        let obstacles = Mask::load(&example("chenonceau_obstacles.png"))
            .unwrap()
            .resize_nearest(128, 128);
        check_zero_outside(&flow, &mask, &obstacles);
        assert!(flow.max_speed() > 0.0, "{sim}: no motion");
    }
}

#[test]
fn a_flow_file_with_depth_and_obstacle_depth() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (w, h) = (96, 64);
    image::RgbImage::from_pixel(w, h, image::Rgb([40, 90, 160]))
        .save(d.join("photo.png"))
        .unwrap();
    Mask::from_fn(w as usize, h as usize, |_, y| y >= 20)
        .save_png(&d.join("mask.png"))
        .unwrap();
    let rock = |x: usize, y: usize| (x as f64 - 48.0).hypot(y as f64 - 42.0) < 6.0;
    Mask::from_fn(w as usize, h as usize, rock)
        .save_png(&d.join("rock.png"))
        .unwrap();
    let flow = MotionField::from_fn(w as usize, h as usize, |_, y| {
        if y >= 20 { [0.8, 0.1] } else { [0.0, 0.0] }
    });
    sim::write_flow(&d.join("in.flo"), &flow).unwrap();
    // 16-bit depth PNG: nearer at the bottom.
    let depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(w, h, |_, y| {
        image::Luma([(60000 / (y + 10)) as u16])
    });
    depth.save(d.join("depth.png")).unwrap();
    // The rock stands out of the water (depth 10x nearer than the surface).
    formats::npy::write_npy(
        &d.join("rock_depth.npy"),
        &[h as usize, w as usize],
        &vec![1.0; (w * h) as usize],
    )
    .unwrap();
    let args: Vec<String> = [
        "motion",
        "--image",
        "photo.png",
        "--mask",
        "mask.png",
        "--flow",
        "in.flo",
        "--depth",
        "depth.png",
        "--obstacles",
        "rock.png",
        "--obstacle-depth",
        "rock_depth.npy",
        "--out",
        "out.npy",
        "--steps",
        "15",
    ]
    .map(String::from)
    .to_vec();
    run_ok(&args, d);
    let out = read_flow(&d.join("out.npy")).unwrap();
    for y in 0..h as usize {
        for x in 0..w as usize {
            if rock(x, y) || y < 20 {
                assert_eq!(out.get(x, y), [0.0, 0.0]);
            }
        }
    }
    // A rock behind the surface (submerged) does not block: motion continues over it.
    formats::npy::write_npy(
        &d.join("rock_depth.npy"),
        &[h as usize, w as usize],
        &vec![1e6; (w * h) as usize],
    )
    .unwrap();
    run_ok(&args, d);
    let out = read_flow(&d.join("out.npy")).unwrap();
    assert!(out.get(48, 42)[0] > 0.1, "{:?}", out.get(48, 42));
}

#[test]
fn bad_inputs_give_one_clear_line_and_exit_code_1() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("m.flo");
    let with = |flag: &str, value: &str| {
        let mut a = example_args(&out);
        let i = a.iter().position(|x| x == flag).unwrap();
        a[i + 1] = value.to_string();
        a
    };
    // Mask of another size.
    Mask::filled(100, 50, true)
        .save_png(&d.join("small_mask.png"))
        .unwrap();
    run_err(
        &with("--mask", "small_mask.png"),
        d,
        &["small_mask.png", "100x50", "1024x768"],
    );
    // Empty mask.
    Mask::filled(1024, 768, false)
        .save_png(&d.join("empty.png"))
        .unwrap();
    run_err(&with("--mask", "empty.png"), d, &["empty.png", "empty"]);
    // Hints outside the image.
    std::fs::write(
        d.join("far.json"),
        r#"{"hints": [{"x": 5000, "y": 10, "u": 1, "v": 0}]}"#,
    )
    .unwrap();
    run_err(&with("--hints", "far.json"), d, &["far.json", "outside"]);
    // Not a hints file.
    std::fs::write(d.join("junk.json"), "{ nope").unwrap();
    run_err(&with("--hints", "junk.json"), d, &["junk.json"]);
    // Missing and corrupt files.
    run_err(&with("--image", "missing.jpg"), d, &["missing.jpg"]);
    std::fs::write(d.join("text.png"), "this is not an image").unwrap();
    run_err(&with("--image", "text.png"), d, &["text.png"]);
    // NaN and non-positive depth inside the fluid.
    let mut nan = vec![1.0f32; 1024 * 768];
    nan[700 * 1024 + 100] = f32::NAN;
    formats::npy::write_npy(&d.join("nan.npy"), &[768, 1024], &nan).unwrap();
    let mut a = example_args(&out);
    a.extend(["--depth", "nan.npy"].map(String::from));
    run_err(&a, d, &["nan.npy", "NaN", "(100, 700)"]);
    formats::npy::write_npy(&d.join("zero.npy"), &[768, 1024], &vec![0.0; 1024 * 768]).unwrap();
    let mut a = example_args(&out);
    a.extend(["--depth", "zero.npy"].map(String::from));
    run_err(&a, d, &["zero.npy", "positive"]);
    // A flow with NaN.
    let mut bad = MotionField::zeros(1024, 768);
    bad.set(3, 4, [f32::NAN, 0.0]);
    common::write_flo_unchecked(&d.join("nan.flo"), &bad);
    let mut a: Vec<String> = example_args(&out).into_iter().collect();
    let i = a.iter().position(|x| x == "--hints").unwrap();
    a.drain(i..i + 2);
    a.extend(["--flow", "nan.flo"].map(String::from));
    run_err(&a, d, &["nan.flo", "non-finite", "(3, 4)"]);
    // Unwritable output.
    run_err(&with("--out", "no/such/dir/m.flo"), d, &["no/such/dir"]);
    run_err(&with("--out", "m.txt"), d, &["m.txt", ".flo"]);
    // Bad option value.
    let mut a = example_args(&out);
    a.extend(["--incompressibility", "1.5"].map(String::from));
    run_err(&a, d, &["incompressibility"]);
}

#[test]
fn help_explains_the_flags() {
    let dir = tempfile::tempdir().unwrap();
    let out = slr(&["--help"], dir.path());
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("motion"));
    let out = slr(&["motion", "--help"], dir.path());
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--image",
        "--mask",
        "--hints",
        "--flow",
        "--sim",
        "--depth",
        "--depth-kind",
        "--obstacles",
        "--steps",
        "--incompressibility",
        "--size",
        "--out",
        "--viz",
    ] {
        assert!(text.contains(flag), "motion --help lacks {flag}");
    }
}

/// `--motion-checkpoint`: the motion translator (the official random-init motion checkpoint)
/// refines the motion the hints give, exactly as the library's `refine_motion` does on the
/// plain motion, in `slr motion` and in `slr animate`.
#[test]
fn the_motion_translator_refines_the_hint_motion() {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let ckpt = official.join("motion_random_init.pth");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let plain = d.join("plain.flo");
    let mut args = example_args(&plain);
    args.extend(["--sim", "none"].map(String::from));
    run_ok(&args, d);
    let refined = d.join("refined.npy");
    let mut args = example_args(&refined);
    args.extend(
        [
            "--sim",
            "none",
            "--size",
            "256",
            "--motion-checkpoint",
            s(&ckpt),
        ]
        .map(String::from),
    );
    run_ok(&args, d);
    let got = read_flow(&refined).unwrap();
    assert_eq!((got.width(), got.height()), (256, 256));

    let device = burn::prelude::Device::flex();
    let net =
        model::MotionTranslator::load(&model::Checkpoint::open(&ckpt).unwrap(), &device).unwrap();
    let still = infer::Still::load(&example("chenonceau.jpg")).unwrap();
    let fluid = Mask::load(&example("chenonceau_mask.png"))
        .unwrap()
        .minus(&Mask::load(&example("chenonceau_obstacles.png")).unwrap());
    let plain = read_flow(&plain).unwrap();
    let want = infer::refine_motion(&net, &still, &fluid, &plain, 256, false, &device).unwrap();
    let err = got
        .into_planar()
        .iter()
        .zip(want.into_planar())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        err < 1e-4,
        "the CLI's refined motion differs from the library's by {err}"
    );

    // slr animate with hints and the translator (the pixel renderer at 64 x 64).
    let frames = d.join("frames.npy");
    let mut args = example_args(&frames);
    args[0] = "animate".into();
    args.extend(
        [
            "--motion-checkpoint",
            s(&ckpt),
            "--motion-size",
            "256",
            "--size",
            "64",
            "--frames",
            "2",
        ]
        .map(String::from),
    );
    run_ok(&args, d);
    let arr = formats::npy::read_npy(&frames).unwrap();
    assert_eq!(arr.shape[1..], [3, 768, 1024], "{:?}", arr.shape);
    assert!(arr.data.iter().all(|v| v.is_finite()));

    // A bad translator size is named by its own flag.
    let mut args = example_args(&d.join("bad.npy"));
    args.extend(["--motion-checkpoint", s(&ckpt), "--motion-size", "0"].map(String::from));
    run_err(&args, d, &["--motion-size", "must be positive"]);
}
