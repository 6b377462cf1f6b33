//! End-to-end tests of the perception networks: `slr depth`, `slr flow`, `--depth-model` on
//! `slr motion`, and `slr prepare --dataset videos` (with the reference fixtures' random
//! weights: the pipeline, not the quality).

use std::path::Path;

mod common;

use common::{err, example, ok, s, slr};

fn npy(path: &Path) -> formats::npy::NpyArray {
    formats::npy::read_npy(path).unwrap()
}

#[test]
fn depth_writes_npy_png_and_a_picture_at_the_photos_size() {
    let Some(model) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let photo = model.join("input.png");
    ok(
        &[
            "depth",
            "--image",
            s(&photo),
            "--depth-model",
            s(&model),
            "--size",
            "182",
            "--out",
            "d.npy",
            "--viz",
            "v.png",
        ],
        d,
    );
    let depth = npy(&d.join("d.npy"));
    assert_eq!(depth.shape, vec![240, 320]);
    // The same as transformers' post-processed depth.
    let reference = npy(&model.join("post_processed_depth.npy"));
    let top = reference.data.iter().fold(0f32, |m, v| m.max(v.abs()));
    let worst = depth
        .data
        .iter()
        .zip(&reference.data)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(worst <= 1e-3 * top, "{worst}");
    let viz = image::open(d.join("v.png")).unwrap();
    assert_eq!((viz.width(), viz.height()), (320, 240));
    ok(
        &[
            "depth",
            "--image",
            s(&photo),
            "--depth-model",
            s(&model),
            "--out",
            "d.png",
        ],
        d,
    );
    let png = image::open(d.join("d.png")).unwrap().to_luma16();
    assert_eq!((png.width(), png.height()), (320, 240));
    let (lo, hi) = png
        .pixels()
        .fold((u16::MAX, 0), |(a, b), p| (a.min(p.0[0]), b.max(p.0[0])));
    assert_eq!((lo, hi), (0, 65535), "normalised");
}

/// `slr depth` on a JPEG photo against transformers on `Image.open(photo)`
/// (`tests/data/depth_chenonceau_182.json`: the post-processed depth at a 12 x 9 grid of pixels,
/// its range, how it was made). The JPEG's decoding is part of it: the `image` crate's decoder
/// left this 3.7e-3 of the largest value away, libjpeg 1.6e-6.
#[cfg(feature = "libjpeg")]
#[test]
fn depth_on_a_jpeg_photo_matches_transformers() {
    let Some(model) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data::repo_root().join("tests/data/depth_chenonceau_182.json"))
            .unwrap(),
    )
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let photo = example("chenonceau.jpg");
    let args = ["depth", "--image", s(&photo), "--depth-model", s(&model)];
    ok(
        &[&args[..], &["--size", "182", "--out", "d.npy"]].concat(),
        d,
    );
    let depth = npy(&d.join("d.npy"));
    assert_eq!(depth.shape, vec![768, 1024]);
    let f = |v: &serde_json::Value| v.as_f64().unwrap() as f32;
    let top = f(&reference["max"]);
    let tolerance = 1e-4 * top;
    let (lo, hi) = depth
        .data
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    assert!((lo - f(&reference["min"])).abs() <= tolerance, "min {lo}");
    assert!((hi - top).abs() <= tolerance, "max {hi}");
    let index = |v: &serde_json::Value| v.as_u64().unwrap() as usize;
    let rows = reference["rows"].as_array().unwrap();
    let cols = reference["cols"].as_array().unwrap();
    for (y, row) in rows.iter().zip(reference["values"].as_array().unwrap()) {
        for (x, want) in cols.iter().zip(row.as_array().unwrap()) {
            let got = depth.data[index(y) * 1024 + index(x)];
            assert!(
                (got - f(want)).abs() <= tolerance,
                "({y}, {x}): {got} against {want}"
            );
        }
    }
}

#[test]
fn depth_refuses_bad_models_and_photos_and_writes_nothing() {
    let Some(model) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let photo = model.join("input.png");
    // A folder without config.json.
    err(
        &[
            "depth",
            "--image",
            s(&photo),
            "--depth-model",
            s(d),
            "--out",
            "d.npy",
        ],
        d,
        &["config.json"],
    );
    // A config of another architecture.
    let other = d.join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(
        other.join("config.json"),
        r#"{"model_type": "depth_anything", "backbone_config": {"model_type": "convnext"}}"#,
    )
    .unwrap();
    err(
        &[
            "depth",
            "--image",
            s(&photo),
            "--depth-model",
            s(&other),
            "--out",
            "d.npy",
        ],
        d,
        &["config.json", "DINOv2"],
    );
    // A missing key, named.
    let broken = d.join("broken");
    std::fs::create_dir(&broken).unwrap();
    std::fs::copy(model.join("config.json"), broken.join("config.json")).unwrap();
    let ckpt = model::Checkpoint::open(&model.join("model.safetensors")).unwrap();
    let mut tensors = ckpt.tensors().clone();
    tensors.remove("head.conv2.weight");
    let kept = model::Checkpoint::from_tensors(Path::new("x"), tensors, None);
    kept.save_safetensors(&broken.join("model.safetensors"), |_| true, &[])
        .unwrap();
    err(
        &[
            "depth",
            "--image",
            s(&photo),
            "--depth-model",
            s(&broken),
            "--out",
            "d.npy",
        ],
        d,
        &["model.safetensors", "head.conv2.weight"],
    );
    // A photo smaller than one patch.
    image::RgbImage::new(200, 3)
        .save(d.join("thin.png"))
        .unwrap();
    err(
        &[
            "depth",
            "--image",
            "thin.png",
            "--depth-model",
            s(&model),
            "--size",
            "14",
            "--out",
            "d.npy",
        ],
        d,
        &["patch"],
    );
    assert!(!d.join("d.npy").exists(), "nothing written");
}

#[test]
fn flow_matches_raft_and_checks_the_frames() {
    let Some(fixtures) = testkit::shared_for_test("fixtures/flow") else {
        return;
    };
    let Some(frames) = testkit::shared_for_test("data/datasets/frames_sample/vtest_00700_320x180")
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let weights = fixtures.join("raft_large_random_init.pth");
    // The fixture's input: rows 2..178 of the first two frames (176 rows: no padding).
    let crop = |name: &str, out: &str| {
        let img = image::open(frames.join(name)).unwrap().to_rgb8();
        image::imageops::crop_imm(&img, 0, 2, 320, 176)
            .to_image()
            .save(d.join(out))
            .unwrap();
    };
    crop("000000.png", "a.png");
    crop("000001.png", "b.png");
    ok(
        &[
            "flow",
            "--frames",
            "a.png",
            "b.png",
            "--flow-model",
            s(&weights),
            "--iters",
            "4",
            "--out",
            "f.npy",
            "--viz",
            "f.png",
        ],
        d,
    );
    let flow = npy(&d.join("f.npy"));
    assert_eq!(flow.shape, vec![1, 2, 176, 320]);
    let reference = npy(&fixtures.join("flow_update4.npy"));
    let top = reference.data.iter().fold(0f32, |m, v| m.max(v.abs()));
    let worst = flow
        .data
        .iter()
        .zip(&reference.data)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(worst <= 1e-3 * top, "{worst} of {top}");
    // A frame size that is not a multiple of 8 is padded and cropped back.
    let a = frames.join("000000.png");
    ok(
        &[
            "flow",
            "--frames",
            s(&a),
            s(&frames.join("000001.png")),
            "--flow-model",
            s(&weights),
            "--iters",
            "2",
            "--out",
            "g.flo",
        ],
        d,
    );
    assert_eq!(sim::read_flow(&d.join("g.flo")).unwrap().height(), 180);
    // Frames of different sizes.
    image::RgbImage::new(64, 64)
        .save(d.join("small.png"))
        .unwrap();
    err(
        &[
            "flow",
            "--frames",
            s(&a),
            "small.png",
            "--flow-model",
            s(&weights),
            "--out",
            "h.flo",
        ],
        d,
        &["small.png", "same size"],
    );
    assert!(!d.join("h.flo").exists());
}

#[test]
fn motion_takes_its_depth_from_the_network() {
    let Some(model) = testkit::shared_for_test("fixtures/depth") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let common = [
        "motion",
        "--image",
        s(&example("chenonceau.jpg")).to_string().leak(),
        "--mask",
        s(&example("chenonceau_mask.png")).to_string().leak(),
        "--hints",
        s(&example("chenonceau_hints.json")).to_string().leak(),
        "--steps",
        "3",
        "--size",
        "128",
    ];
    let mut with_net = common.to_vec();
    with_net.extend([
        "--depth-model",
        s(&model),
        "--depth-size",
        "182",
        "--out",
        "net.npy",
    ]);
    ok(&with_net, d);
    // The same as the depth written by `slr depth` and read back as disparity.
    ok(
        &[
            "depth",
            "--image",
            s(&example("chenonceau.jpg")),
            "--depth-model",
            s(&model),
            "--size",
            "182",
            "--out",
            "d.npy",
        ],
        d,
    );
    let mut with_file = common.to_vec();
    with_file.extend([
        "--depth",
        "d.npy",
        "--depth-kind",
        "disparity",
        "--out",
        "file.npy",
    ]);
    ok(&with_file, d);
    let (a, b) = (npy(&d.join("net.npy")), npy(&d.join("file.npy")));
    assert_eq!(a.shape, b.shape);
    // The disparity floor only touches zeros, which this network does not predict here.
    let worst = a
        .data
        .iter()
        .zip(&b.data)
        .fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(worst < 1e-3, "{worst}");
    // Not with --depth.
    let mut both = with_net.clone();
    both.extend(["--depth", "d.npy"]);
    let out = slr(&both, d);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn videos_become_a_folder_dataset_and_a_second_run_skips_them() {
    let Some(fixtures) = testkit::shared_for_test("fixtures/flow") else {
        return;
    };
    let Some(datasets) = testkit::shared_for_test("data/datasets") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let videos = d.join("videos");
    std::fs::create_dir(&videos).unwrap();
    std::fs::copy(
        datasets.join("holynski_sample/train/00001_00000_gt.mp4"),
        videos.join("river.mp4"),
    )
    .unwrap();
    std::fs::copy(
        datasets.join("corrupt/truncated_mdat_gt.mp4"),
        videos.join("broken.mp4"),
    )
    .unwrap();
    let weights = fixtures.join("raft_large_random_init.pth");
    let args = [
        "prepare",
        "--dataset",
        "videos",
        "--root",
        "videos",
        "--out",
        "ds",
        "--flow-model",
        s(&weights).to_string().leak(),
        "--size",
        "72",
        "--max-frames",
        "5",
        "--flow-window",
        "3",
        "--iters",
        "2",
    ];
    let out = slr(&args, d);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("broken"), "{stderr}");
    let clip = d.join("ds/river");
    let frames: Vec<_> = std::fs::read_dir(clip.join("frames")).unwrap().collect();
    assert_eq!(frames.len(), 5);
    let flow = npy(&clip.join("flow.npy"));
    assert_eq!(flow.shape, vec![2, 72, 128]);
    // The mean of the first three pairs' flows, as `slr flow` computes each.
    let mut mean = vec![0f32; 2 * 72 * 128];
    for k in 0..3 {
        let (a, b) = (
            clip.join(format!("frames/{k:06}.png")),
            clip.join(format!("frames/{:06}.png", k + 1)),
        );
        let f = format!("f{k}.npy");
        ok(
            &[
                "flow",
                "--frames",
                s(&a),
                s(&b),
                "--flow-model",
                s(&weights),
                "--iters",
                "2",
                "--out",
                &f,
            ],
            d,
        );
        for (m, v) in mean.iter_mut().zip(npy(&d.join(&f)).data) {
            *m += v / 3.0;
        }
    }
    let worst = mean
        .iter()
        .zip(&flow.data)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(worst < 1e-4, "{worst}");
    assert!(d.join("ds/index.json").is_file());
    assert!(d.join("ds/avr_image/river.png").is_file());
    // A second run keeps the finished clip.
    let out = slr(&args, d);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("river: already prepared"), "{stderr}");
}
