//! `slr bench`: every figure measured and reported (plain and JSON), the training step with the
//! official loss stack on random VGG19 weights, and the device errors of `--device cuda` and
//! `--devices N`.

mod common;
use common::{err, ok};

/// The figures of a `--json` report, by name and size.
fn figures(json: &str) -> Vec<serde_json::Value> {
    let report: serde_json::Value = serde_json::from_str(json).expect("one JSON object");
    assert_eq!(report["device"], "cpu");
    // How the binary was built (a `cargo test` build of the workspace poisons the kernels).
    assert!(matches!(report["build"].as_str(), Some("dev" | "release")));
    assert!(report["kernels_poisoned"].is_boolean());
    // Which processor, and the kernels' instruction set on it.
    assert!(!report["cpu"]["name"].as_str().expect("cpu name").is_empty());
    assert!(matches!(
        report["cpu"]["simd"].as_str(),
        Some("avx512" | "avx2" | "baseline")
    ));
    report["figures"].as_array().expect("figures").clone()
}

#[test]
fn bench_reports_every_inference_figure() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let json = ok(
        &[
            "bench",
            "--size",
            "64",
            "--repeats",
            "1",
            "--only",
            "encode,render,motion,lpips,ssim",
            "--json",
        ],
        d,
    );
    let figs = figures(&json);
    let names: Vec<(&str, &str)> = figs
        .iter()
        .map(|f| (f["name"].as_str().unwrap(), f["size"].as_str().unwrap()))
        .collect();
    assert_eq!(
        names,
        [
            ("encode", "W=64"),
            ("render_frame", "W=64"),
            ("motion_translator", "W=256"),
            ("lpips", "384x512"),
            ("ssim", "384x512"),
        ]
    );
    for f in &figs {
        let m = f["median_s"].as_f64().unwrap();
        assert!(m > 0.0 && m.is_finite(), "{f}");
        assert_eq!(f["runs"], 1);
        if cfg!(target_os = "linux") {
            assert!(f["host_peak_mib"].as_f64().unwrap() > 10.0, "{f}");
        }
    }
    // The translator needs multiples of 256: the report says it rounded up.
    assert!(
        figs[2]["note"].as_str().unwrap().contains("rounded up"),
        "{}",
        figs[2]
    );
    // The plain report: one line per figure.
    let plain = ok(
        &[
            "bench",
            "--size",
            "64",
            "--repeats",
            "1",
            "--only",
            "ssim,encode",
        ],
        d,
    );
    let lines: Vec<&str> = plain.lines().collect();
    assert_eq!(lines.len(), 2, "{plain}");
    assert!(
        lines[0].starts_with("encode") && lines[0].contains("median"),
        "{plain}"
    );
    assert!(lines[1].starts_with("ssim"), "{plain}");
}

#[test]
fn bench_times_the_official_training_step() {
    let dir = tempfile::tempdir().unwrap();
    let json = ok(
        &[
            "bench",
            "--only",
            "train",
            "--train-size",
            "32",
            "--repeats",
            "1",
            "--json",
        ],
        dir.path(),
    );
    let figs = figures(&json);
    assert_eq!(figs.len(), 1);
    let f = &figs[0];
    assert_eq!(f["name"], "train_step");
    assert_eq!(f["size"], "W=32 batch=1");
    assert!(f["median_s"].as_f64().unwrap() > 0.0);
    assert!(
        f["note"]
            .as_str()
            .unwrap()
            .contains("VGG19 with random weights"),
        "{f}"
    );
}

#[test]
fn bench_and_train_refuse_devices_they_cannot_have() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    if !model::device_names().contains(&"cuda") {
        err(
            &["bench", "--device", "cuda", "--only", "ssim"],
            d,
            &["cuda", "--features cuda"],
        );
        err(
            &[
                "train",
                "--device",
                "cuda",
                "--devices",
                "2",
                "--stage",
                "fluid",
                "--config",
                "configs/fluid.toml",
                "--dataset",
                "folder",
                "--root",
                ".",
            ],
            d,
            &["cuda", "--features cuda"],
        );
    }
    err(
        &["bench", "--only", "train", "--batch", "3", "--devices", "2"],
        d,
        &["--batch 3", "--devices 2"],
    );
    err(&["bench", "--repeats", "0"], d, &["--repeats"]);
}
