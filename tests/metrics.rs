//! End-to-end tests of `slr metrics` on the reference pairs of `../shared/fixtures/metrics`.

mod common;

use common::slr;

#[test]
fn json_output_has_the_four_metrics_and_matches_the_reference() {
    let Some(dir) = testkit::shared_for_test("fixtures/metrics") else {
        return;
    };
    let Some(weights) = testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors") else {
        return;
    };
    let pairs = dir.join("pairs");
    let (a, b) = (
        pairs.join("1_a_astronaut.png"),
        pairs.join("1_b_astronaut_jpeg_q10.png"),
    );
    let out = slr(
        &[
            "metrics",
            "--pred",
            b.to_str().unwrap(),
            "--gt",
            a.to_str().unwrap(),
            "--json",
            "--lpips-weights",
            weights.to_str().unwrap(),
        ],
        &dir,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("reference.json")).unwrap())
            .unwrap();
    let want = &reference["pairs"][1];
    for (key, rkey, tol) in [
        ("lpips", "lpips_standard_[-1,1]", 1e-4),
        ("lpips_slr", "lpips_slrsfs_[0,1]_no_normalize", 1e-4),
        ("psnr", "psnr", 1e-3),
        ("ssim", "ssim_slrsfs_numpy", 1e-4),
    ] {
        let got = v[key]
            .as_f64()
            .unwrap_or_else(|| panic!("no number '{key}' in {v}"));
        assert!(
            (got - want[rkey].as_f64().unwrap()).abs() <= tol,
            "{key}: {got}"
        );
    }
}

#[test]
fn mismatched_sizes_and_missing_files_are_one_line_errors() {
    let Some(dir) = testkit::shared_for_test("fixtures/metrics") else {
        return;
    };
    let Some(weights) = testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    image::RgbImage::new(10, 8)
        .save(tmp.path().join("small.png"))
        .unwrap();
    // A cut-off JPEG (decoders fill the rest with grey) and a text file named .png.
    let corrupt = data::shared_path("data/datasets/corrupt").unwrap();
    for name in ["truncated_input.jpg", "text_as_image.png"] {
        std::fs::copy(corrupt.join(name), tmp.path().join(name)).unwrap();
    }
    let a = dir.join("pairs/0_a_astronaut.png");
    let w = weights.to_str().unwrap();
    for (pred, needle) in [
        ("small.png", "10x8"),
        ("missing.png", "missing.png"),
        ("truncated_input.jpg", "truncated JPEG"),
        ("text_as_image.png", "text_as_image.png"),
    ] {
        let out = slr(
            &[
                "metrics",
                "--pred",
                pred,
                "--gt",
                a.to_str().unwrap(),
                "--lpips-weights",
                w,
            ],
            tmp.path(),
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }
}
