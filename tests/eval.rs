//! End-to-end tests of `slr eval`: a checkpoint on the CLAW sample (JSON structure, all vs
//! fluid region, shards merged), one sequence against its video, and errors.

use std::path::Path;

mod common;

use common::{ok, slr};

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

const KEYS: [&str; 4] = ["lpips", "lpips_slr", "psnr", "ssim"];

#[test]
fn checkpoint_on_the_claw_sample() {
    let (Some(official), Some(claw)) = (
        testkit::shared_for_test("fixtures/official"),
        testkit::shared_for_test("data/datasets/claw_sample"),
    ) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let ckpt = official.join("slr_v1_random_init.pth");
    let base = [
        "eval",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--dataset",
        "claw",
        "--root",
        claw.to_str().unwrap(),
        "--size",
        "64",
        "--frames",
        "4",
    ];
    let table = ok(&[&base[..], &["--out", "all.json"]].concat(), d);
    assert!(table.contains("| **overall** | fluid |"), "{table}");
    let all = json(&d.join("all.json"));
    for region in ["all", "fluid"] {
        for k in KEYS {
            assert!(all["overall"][region][k].as_f64().unwrap().is_finite());
        }
    }
    let videos = all["videos"].as_object().unwrap();
    assert_eq!(videos.len(), 3);
    for (name, v) in videos {
        assert_eq!(v["frames"], 4, "{name}");
        assert_eq!(v["per_frame"].as_array().unwrap().len(), 4);
        // The fluid region replaces the static part by the input: it must score differently.
        assert_ne!(v["all"]["psnr"], v["fluid"]["psnr"], "{name}");
    }
    // The water scene moves in a small part of the frame: the fluid-region PSNR is far higher.
    let forest = &videos["forest-stream-over-limestone-ledges-eulerian-warp-of-still"];
    assert!(
        forest["fluid"]["psnr"].as_f64().unwrap() > forest["all"]["psnr"].as_f64().unwrap() + 3.0
    );
    // Overall = mean over all frames of all videos.
    let frames: Vec<f64> = videos
        .values()
        .flat_map(|v| {
            v["per_frame"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f["all"]["ssim"].as_f64().unwrap())
        })
        .collect();
    let mean = frames.iter().sum::<f64>() / frames.len() as f64;
    assert!((mean - all["overall"]["all"]["ssim"].as_f64().unwrap()).abs() < 1e-12);
    // Shards merged give the same result.
    ok(
        &[&base[..], &["--shard", "1/2", "--out", "a.json"]].concat(),
        d,
    );
    ok(
        &[&base[..], &["--shard", "2/2", "--out", "b.json"]].concat(),
        d,
    );
    assert_eq!(
        json(&d.join("a.json"))["videos"].as_object().unwrap().len(),
        2
    );
    ok(
        &["eval", "merge", "a.json", "b.json", "--out", "merged.json"],
        d,
    );
    let merged = json(&d.join("merged.json"));
    for region in ["all", "fluid"] {
        for k in KEYS {
            let (a, b) = (
                merged["overall"][region][k].as_f64().unwrap(),
                all["overall"][region][k].as_f64().unwrap(),
            );
            assert!((a - b).abs() < 1e-9, "{region} {k}: {a} vs {b}");
        }
    }
}

#[test]
fn one_sequence_against_its_video() {
    let Some(claw) = testkit::shared_for_test("data/datasets/claw_sample") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let scene = claw.join("test/man-talking-in-car-qcif-carphone");
    let (mp4, flo, jpg) = (
        scene.with_extension("mp4"),
        scene.with_extension("flo"),
        claw.join("test/man-talking-in-car-qcif-carphone_input.jpg"),
    );
    // The ground truth itself as prediction: perfect scores in the whole image.
    std::fs::create_dir(d.join("gt")).unwrap();
    let v = data::Video::open(&mp4).unwrap();
    for (i, f) in v.read_frames(&[0, 1, 2]).unwrap().into_iter().enumerate() {
        f.into_image()
            .save(d.join(format!("gt/{i:06}.png")))
            .unwrap();
    }
    ok(
        &[
            "eval",
            "--pred",
            "gt",
            "--gt",
            mp4.to_str().unwrap(),
            "--flow",
            flo.to_str().unwrap(),
            "--input",
            jpg.to_str().unwrap(),
            "--out",
            "gt.json",
        ],
        d,
    );
    let r = json(&d.join("gt.json"));
    assert_eq!(r["overall"]["all"]["lpips"].as_f64().unwrap(), 0.0);
    assert!(r["overall"]["all"]["ssim"].as_f64().unwrap() > 0.9999);
    assert!(r["overall"]["all"]["psnr"].as_f64().unwrap() > 60.0);
    // The pixel renderer's loop, evaluated.
    ok(
        &[
            "animate",
            "--image",
            jpg.to_str().unwrap(),
            "--flow",
            flo.to_str().unwrap(),
            "--frames",
            "3",
            "--out",
            "pred",
        ],
        d,
    );
    ok(
        &[
            "eval",
            "--pred",
            "pred",
            "--gt",
            mp4.to_str().unwrap(),
            "--flow",
            flo.to_str().unwrap(),
            "--input",
            jpg.to_str().unwrap(),
            "--out",
            "pred.json",
        ],
        d,
    );
    let p = json(&d.join("pred.json"));
    assert_eq!(p["videos"]["pred"]["frames"], 3);
    assert!(
        p["overall"]["all"]["psnr"].as_f64().unwrap()
            < r["overall"]["all"]["psnr"].as_f64().unwrap()
    );
    // Errors: one line each.
    for (args, needle) in [
        (
            vec![
                "eval",
                "--pred",
                "missing",
                "--gt",
                mp4.to_str().unwrap(),
                "--flow",
                flo.to_str().unwrap(),
            ],
            "missing",
        ),
        (
            vec![
                "eval",
                "--pred",
                "pred",
                "--gt",
                "none.mp4",
                "--flow",
                flo.to_str().unwrap(),
            ],
            "none.mp4",
        ),
        (
            vec!["eval", "merge", "nothing.json", "--out", "m.json"],
            "nothing.json",
        ),
    ] {
        let out = slr(&args, d);
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{e}");
        assert!(e.trim().lines().count() == 1 && e.contains(needle), "{e}");
    }
}
