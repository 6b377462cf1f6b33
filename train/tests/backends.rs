//! The same training run on two backends: two iterations of the fluid stage (L1, hinge GAN
//! with feature matching; the joint stage's five networks take lavapipe minutes) on wgpu (Mesa's lavapipe in CI) log the CPU run's losses within
//! 1e-3. Runs where the build has the wgpu backend (`--features model/wgpu`, as CI builds);
//! elsewhere it says so and passes.

use std::path::Path;

use burn::prelude::*;
use train::{PerceptualNet, Stage, TrainConfig};

mod common;
use common::{options, small_clips};

/// The `log.jsonl` lines of a run: each term's value by name, per iteration.
fn losses(run: &Path) -> Vec<serde_json::Map<String, serde_json::Value>> {
    std::fs::read_to_string(run.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .map(|v| v.as_object().unwrap().clone())
        .collect()
}

#[test]
fn two_iterations_on_wgpu_log_the_cpus_losses() {
    if !model::device_names().contains(&"wgpu") {
        println!("skipped: this build has no wgpu backend (build with --features model/wgpu)");
        return;
    }
    let wgpu = match model::device_named("wgpu") {
        Ok(d) => d,
        Err(e) if std::env::var_os("SLR_ALLOW_SKIP").is_some() => {
            println!("skipped: {e}");
            return;
        }
        Err(e) => panic!("{e} (set SLR_ALLOW_SKIP=1 to skip where no adapter exists)"),
    };
    let dir = tempfile::tempdir().unwrap();
    let root = small_clips(dir.path());
    let config = TrainConfig {
        stage: Stage::Fluid,
        size: 32,
        batch: 2,
        epoch_iters: 10,
        max_epochs: 1,
        gan: true,
        perceptual_net: PerceptualNet::None,
        checkpoint_every: 10,
        holdout: 1,
        validation_batches: 1,
        workers: 1,
        ..TrainConfig::default()
    };
    let run = |device: Device, name: &str| {
        let out = dir.path().join(name);
        let mut opts = options(config.clone(), &root, &out);
        opts.device = device.autodiff();
        opts.max_iters = Some(2);
        train::train(&opts).unwrap();
        losses(&out)
    };
    let cpu = run(Device::flex(), "cpu");
    let gpu = run(wgpu, "wgpu");
    assert_eq!(cpu.len(), 2);
    assert_eq!(gpu.len(), 2);
    let mut compared = 0;
    for (i, (c, g)) in cpu.iter().zip(&gpu).enumerate() {
        for (key, value) in c {
            if matches!(key.as_str(), "seconds" | "iteration" | "epoch") {
                continue;
            }
            let (Some(a), Some(b)) = (value.as_f64(), g.get(key).and_then(|v| v.as_f64())) else {
                continue;
            };
            let diff = (a - b).abs();
            println!("iteration {i} {key}: cpu {a:.6} wgpu {b:.6} (|diff| {diff:.2e})");
            assert!(
                diff <= 1e-3 * a.abs().max(1.0),
                "iteration {i} {key}: cpu {a} vs wgpu {b}"
            );
            compared += 1;
        }
    }
    assert!(compared >= 10, "only {compared} values compared");
}
