//! Metrics against `../shared/fixtures/metrics/reference.json` (values computed by the reference
//! `lpips` 0.1.4 package, numpy and the official SSIM code; see that folder's README).
//! Tolerances: 1e-4 for LPIPS and SSIM, 1e-3 dB for PSNR.

use burn::prelude::*;
use infer::MetricNet;

#[test]
fn metrics_match_the_reference_values() {
    let Some(dir) = testkit::shared_for_test("fixtures/metrics") else {
        return;
    };
    let Some(weights) = testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors") else {
        return;
    };
    let device = Device::flex();
    let net = MetricNet::load(&weights, &device).unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("reference.json")).unwrap())
            .unwrap();
    for pair in reference["pairs"].as_array().unwrap() {
        let (a, b) = (pair["a"].as_str().unwrap(), pair["b"].as_str().unwrap());
        // The reference is (a, b) = (reference, distorted); all four metrics are symmetric.
        let m = net
            .evaluate_files(
                &dir.join("pairs").join(b),
                &dir.join("pairs").join(a),
                &device,
            )
            .unwrap();
        let want = |k: &str| pair[k].as_f64().unwrap();
        println!(
            "{b}: lpips {:.2e}, lpips_slr {:.2e}, psnr {:.2e} dB, ssim {:.2e} off",
            m.lpips - want("lpips_standard_[-1,1]"),
            m.lpips_slr - want("lpips_slrsfs_[0,1]_no_normalize"),
            m.psnr - want("psnr"),
            m.ssim - want("ssim_slrsfs_numpy")
        );
        assert!(
            (m.lpips - want("lpips_standard_[-1,1]")).abs() <= 1e-4,
            "{b} lpips {}",
            m.lpips
        );
        assert!(
            (m.lpips_slr - want("lpips_slrsfs_[0,1]_no_normalize")).abs() <= 1e-4,
            "{b} lpips_slr {}",
            m.lpips_slr
        );
        assert!((m.psnr - want("psnr")).abs() <= 1e-3, "{b} psnr {}", m.psnr);
        assert!(
            (m.ssim - want("ssim_slrsfs_numpy")).abs() <= 1e-4,
            "{b} ssim {}",
            m.ssim
        );
    }
}

#[test]
fn the_official_alexnet_and_lpips_heads_give_the_same_values() {
    let Some(weights) = testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors") else {
        return;
    };
    let device = burn::prelude::Device::flex();
    // The same tensors under the names of torchvision's alexnet .pth and LPIPS's alex.pth.
    let ours = model::Checkpoint::open(&weights).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let (backbone, heads) = (
        tmp.path().join("alexnet.safetensors"),
        tmp.path().join("alex.safetensors"),
    );
    ours.save_safetensors(&backbone, |k| k.starts_with("features."), &[])
        .unwrap();
    let mut lin = std::collections::BTreeMap::new();
    for i in 0..5 {
        lin.insert(
            format!("lin{i}.model.1.weight"),
            ours.tensors()[&format!("lin{i}.weight")].clone(),
        );
    }
    model::Checkpoint::from_tensors(&heads, lin, None)
        .save_safetensors(&heads, |_| true, &[])
        .unwrap();
    let a = infer::MetricNet::load(&weights, &device).unwrap();
    let b = infer::MetricNet::load_official(&backbone, &heads, &device).unwrap();
    let x = burn::prelude::Tensor::<4>::random(
        [1, 3, 64, 64],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &device,
    );
    let y = burn::prelude::Tensor::<4>::random(
        [1, 3, 64, 64],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &device,
    );
    assert_eq!(
        a.evaluate(x.clone(), y.clone()).unwrap(),
        b.evaluate(x, y).unwrap()
    );
}
