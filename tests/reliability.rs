//! Bad input never panics, aborts, hangs or writes NaN: the built binary on degenerate sizes,
//! runaway speeds, bad flags and corrupt files, each refused with one line and exit code 1.

use std::path::Path;
use std::time::{Duration, Instant};

mod common;

use common::{err, example, ok, s, slr};

fn lpips_weights() -> Option<std::path::PathBuf> {
    testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors")
}

#[test]
fn metrics_refuse_images_smaller_than_lpips_needs() {
    let Some(weights) = lpips_weights() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let w = s(&weights);
    for (iw, ih) in [
        (1, 1),
        (2, 2),
        (4, 4),
        (8, 8),
        (16, 16),
        (20, 20),
        (24, 24),
        (28, 28),
        (32, 24),
        (30, 31),
        (70_000, 1),
    ] {
        let img = image::RgbImage::from_fn(iw, ih, |x, y| image::Rgb([x as u8, y as u8, 7]));
        img.save(d.join("a.png")).unwrap();
        err(
            &[
                "metrics",
                "--pred",
                "a.png",
                "--gt",
                "a.png",
                "--lpips-weights",
                w,
            ],
            d,
            &["a.png", &format!("{iw}x{ih}"), "31x31"],
        );
    }
    // The smallest size that works gives finite numbers.
    let img =
        image::RgbImage::from_fn(31, 31, |x, y| image::Rgb([(x * 8) as u8, (y * 8) as u8, 7]));
    img.save(d.join("a.png")).unwrap();
    let noisy =
        image::RgbImage::from_fn(31, 31, |x, y| image::Rgb([(x * 8) as u8, (y * 7) as u8, 9]));
    noisy.save(d.join("b.png")).unwrap();
    let out = ok(
        &[
            "metrics",
            "--pred",
            "b.png",
            "--gt",
            "a.png",
            "--json",
            "--lpips-weights",
            w,
        ],
        d,
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for k in ["lpips", "lpips_slr", "psnr", "ssim"] {
        assert!(v[k].as_f64().is_some_and(f64::is_finite), "{k}: {v}");
    }
}

#[test]
fn eval_refuses_small_frames_and_bad_sizes_before_any_work() {
    let Some(weights) = lpips_weights() else {
        return;
    };
    let Some(root) = testkit::shared_for_test("data/datasets/claw_sample") else {
        return;
    };
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let w = s(&weights);
    // --pred/--gt of 16x16 frames.
    for name in ["pred", "gt"] {
        std::fs::create_dir(d.join(name)).unwrap();
        for k in 0..3 {
            image::RgbImage::new(16, 16)
                .save(d.join(name).join(format!("{k:06}.png")))
                .unwrap();
        }
    }
    sim::write_flo(
        &d.join("flow.flo"),
        &sim::MotionField::from_planar(16, 16, vec![0.5; 2 * 256]).unwrap(),
    )
    .unwrap();
    err(
        &[
            "eval",
            "--pred",
            "pred",
            "--gt",
            "gt",
            "--flow",
            "flow.flo",
            "--frames",
            "3",
            "--lpips-weights",
            w,
        ],
        d,
        &["16x16", "31x31"],
    );
    // A working size the networks cannot take: one error, nothing written.
    let ckpt = official.join("slr_v1_random_init.pth");
    for size in ["0", "1", "7", "100000"] {
        let t = Instant::now();
        err(
            &[
                "eval",
                "--checkpoint",
                s(&ckpt),
                "--dataset",
                "claw",
                "--root",
                s(&root),
                "--size",
                size,
                "--frames",
                "2",
                "--lpips-weights",
                w,
                "--out",
                "eval.json",
            ],
            d,
            &["--size"],
        );
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "{size}: {:?}",
            t.elapsed()
        );
        assert!(!d.join("eval.json").exists());
    }
}

#[test]
fn huge_sizes_are_refused_without_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (image, mask, hints) = (
        example("chenonceau.jpg"),
        example("chenonceau_mask.png"),
        example("chenonceau_hints.json"),
    );
    let common = [
        "--image",
        s(&image),
        "--mask",
        s(&mask),
        "--hints",
        s(&hints),
    ];
    let mut motion = vec!["motion"];
    motion.extend(common);
    motion.extend(["--size", "100000", "--out", "m.flo"]);
    err(&motion, d, &["--size", "largest working size"]);
    let mut animate = vec!["animate"];
    animate.extend(common);
    animate.extend(["--size", "100000", "--out", "a.gif"]);
    err(&animate, d, &["--size", "largest working size"]);
    err(
        &["demo", "--size", "100000", "--out", "."],
        d,
        &["--size", "largest working size"],
    );
    err(
        &[
            "synth", "--size", "100000", "--out", "synth", "--clips", "1",
        ],
        d,
        &["--size", "largest working size"],
    );
    assert!(!d.join("m.flo").exists() && !d.join("a.gif").exists());
}

/// Hints whose speed is `speed` pixels per frame.
fn fast_hints(d: &Path, speed: f64) -> std::path::PathBuf {
    let p = d.join("fast.json");
    std::fs::write(
        &p,
        format!(r#"{{"hints": [{{"x": 500, "y": 650, "u": {speed:e}, "v": 0.0}}]}}"#),
    )
    .unwrap();
    p
}

#[test]
fn runaway_speeds_are_refused_at_once_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let hints = fast_hints(d, 1e20);
    let (image, mask) = (example("chenonceau.jpg"), example("chenonceau_mask.png"));
    for sim in ["2d", "surface", "none"] {
        let t = Instant::now();
        err(
            &[
                "motion",
                "--image",
                s(&image),
                "--mask",
                s(&mask),
                "--hints",
                s(&hints),
                "--sim",
                sim,
                "--size",
                "128",
                "--out",
                "m.flo",
            ],
            d,
            &["hints", "px per frame"],
        );
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "{sim}: {:?}",
            t.elapsed()
        );
        assert!(!d.join("m.flo").exists(), "{sim}: a motion was written");
    }
    // A flow file of such speeds, too.
    let flow = sim::MotionField::from_planar(1024, 768, vec![1e20; 2 * 1024 * 768]).unwrap();
    sim::write_flo(&d.join("fast.flo"), &flow).unwrap();
    err(
        &[
            "animate",
            "--image",
            s(&image),
            "--mask",
            s(&mask),
            "--flow",
            "fast.flo",
            "--size",
            "64",
            "--frames",
            "2",
            "--out",
            "a.gif",
        ],
        d,
        &["px per frame"],
    );
}

#[test]
fn a_non_finite_motion_is_never_written() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nan.flo");
    let mut data = vec![0.5f32; 2 * 8 * 6];
    data[7] = f32::NAN;
    let flow = sim::MotionField::from_planar(8, 6, data).unwrap();
    let e = sim::write_flow(&p, &flow).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
    assert!(!p.exists());
    let e = sim::write_flow(&dir.path().join("nan.npy"), &flow).unwrap_err();
    assert!(e.to_string().contains("non-finite"));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn small_flag_mistakes_are_refused_or_understood() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (image, mask, hints) = (
        example("chenonceau.jpg"),
        example("chenonceau_mask.png"),
        example("chenonceau_hints.json"),
    );
    err(
        &[
            "motion",
            "--image",
            s(&image),
            "--mask",
            s(&mask),
            "--hints",
            s(&hints),
            "--size",
            "64",
            "--stride",
            "0",
            "--out",
            "m.flo",
        ],
        d,
        &["--stride"],
    );
    err(
        &[
            "animate",
            "--image",
            s(&image),
            "--mask",
            s(&mask),
            "--hints",
            s(&hints),
            "--fps",
            "1000000",
            "--out",
            "a.gif",
        ],
        d,
        &["--fps", "240"],
    );
    // A negative speed needs no `=`.
    ok(
        &[
            "animate",
            "--image",
            s(&image),
            "--mask",
            s(&mask),
            "--hints",
            s(&hints),
            "--sim",
            "none",
            "--size",
            "48",
            "--frames",
            "3",
            "--speed",
            "-1",
            "--out",
            "back.gif",
        ],
        d,
    );
    assert!(d.join("back.gif").is_file());
    // An empty training config.
    std::fs::write(d.join("empty.toml"), "").unwrap();
    err(
        &[
            "train",
            "--stage",
            "fluid",
            "--config",
            "empty.toml",
            "--dataset",
            "folder",
            "--root",
            ".",
            "--out",
            "run",
        ],
        d,
        &["empty.toml", "sets nothing"],
    );
    // prepare of a file.
    std::fs::write(d.join("file"), "x").unwrap();
    err(
        &["prepare", "--dataset", "folder", "--root", "file"],
        d,
        &["file", "is a file"],
    );
}

/// No error line says the same cause twice (`x: E: E`), on every corrupt file that the image,
/// flow and motion readers meet.
#[test]
fn errors_say_their_cause_once() {
    let Some(corrupt) = testkit::shared_for_test("data/datasets/corrupt") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mask = example("chenonceau_mask.png");
    let mut names: Vec<String> = std::fs::read_dir(&corrupt)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let mut checked = 0;
    for name in names {
        let path = corrupt.join(&name);
        let args: Vec<&str> = if name.ends_with(".png") || name.ends_with(".jpg") {
            vec![
                "motion",
                "--image",
                s(&path),
                "--mask",
                s(&mask),
                "--hints",
                "h.json",
                "--out",
                "m.flo",
            ]
        } else if name.ends_with(".flo") || name.ends_with(".pth") || name.ends_with(".npy") {
            vec![
                "motion",
                "--image",
                "i.png",
                "--mask",
                "i.png",
                "--flow",
                s(&path),
                "--out",
                "m.flo",
            ]
        } else {
            continue;
        };
        std::fs::write(
            d.join("h.json"),
            r#"{"hints": [{"x": 1, "y": 1, "u": 1, "v": 0}]}"#,
        )
        .unwrap();
        image::RgbImage::new(8, 8).save(d.join("i.png")).unwrap();
        let out = slr(&args, d);
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {e}");
        assert!(!e.contains("panicked"), "{name}: {e}");
        let line = e.lines().next().unwrap_or_default();
        let parts: Vec<&str> = line
            .split(": ")
            .map(str::trim)
            .filter(|p| p.len() > 6)
            .collect();
        for (i, p) in parts.iter().enumerate() {
            assert!(
                !parts[i + 1..]
                    .iter()
                    .any(|q| q.contains(p) || p.contains(q)),
                "{name}: '{p}' is said twice in: {line}"
            );
        }
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} corrupt files were tried");
}
