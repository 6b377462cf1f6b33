//! Seconds per training iteration of stage 3 (joint, GAN and perceptual terms included),
//! batch 1, W = 256, on the CPU backend: median of the per-iteration times the run logs
//! (`cargo bench -p train --bench step`; `SLR_BENCH_ITERS` sets the iterations, default 6, at
//! least 2: the first, with its one-off allocations, is not counted;
//! `RUST_LOG=train=debug` prints the parts of each step). `SLR_BENCH_CONFIG=configs/cpu-fluid.toml`
//! times a preset's step instead (its stage, size, batch and loss terms; no validation).

use burn::prelude::*;
use data::{DatasetKind, PrepareOptions, SynthOptions};
use train::{PerceptualNet, Stage, TrainConfig, TrainOptions};

fn main() {
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_default_env() {
        tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .init();
    }
    let iters: usize = std::env::var("SLR_BENCH_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6)
        .max(2);
    // A relative path is read from the workspace root (cargo runs benches in `train/`).
    let preset = std::env::var_os("SLR_BENCH_CONFIG").map(|p| {
        let path = data::repo_root().join(p);
        TrainConfig::load(&path).expect("the preset")
    });
    let size = preset.as_ref().map_or(256, |c| c.size);
    let dir = tempfile::tempdir().expect("a temporary folder");
    let root = dir.path().join("clips");
    let photo = image::RgbImage::from_fn(3 * size as u32 / 2, size as u32, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, ((x * y) % 256) as u8])
    });
    data::synthesize(
        &photo,
        &root,
        &SynthOptions {
            clips: 2,
            size,
            frames: 12,
            seed: 0,
            shallow_alpha: 0.3,
        },
    )
    .expect("synthetic clips");
    data::prepare(
        DatasetKind::Folder,
        &root,
        &PrepareOptions::default(),
        |_, _, _, _| {},
    )
    .expect("backgrounds");
    let perceptual_net = if data::shared_path("weights").is_ok() {
        PerceptualNet::Alex
    } else {
        PerceptualNet::None
    };
    let base = preset.unwrap_or(TrainConfig {
        stage: Stage::Joint,
        size: 256,
        batch: 1,
        gan: true,
        workers: 1,
        ..TrainConfig::default()
    });
    // One long epoch, no validation, checkpoint or standing pass inside the timed iterations.
    let config = TrainConfig {
        epoch_iters: 1000,
        max_epochs: 1,
        checkpoint_every: 1000,
        holdout: 1,
        validation_batches: 1,
        standing_stats: 0,
        perceptual_net: if base.perceptual_net == PerceptualNet::None {
            PerceptualNet::None
        } else {
            perceptual_net
        },
        ..base
    };
    let label = format!(
        "{:?} W={} batch={}{}{}",
        config.stage,
        config.size,
        config.batch,
        if config.gan { " GAN" } else { "" },
        if config.perceptual > 0.0 && config.perceptual_net != PerceptualNet::None {
            " perceptual"
        } else {
            ""
        }
    );
    let out = dir.path().join("run");
    let opts = TrainOptions {
        config,
        dataset: DatasetKind::Folder,
        root,
        prepared: None,
        init: Vec::new(),
        resume: false,
        overwrite: false,
        max_iters: Some(iters),
        out: out.clone(),
        perceptual_weights: None,
        device: Device::flex().autodiff(),
        replicas: Vec::new(),
        progress: false,
        log_every: 10,
    };
    train::train(&opts).expect("the run");
    let log = std::fs::read_to_string(out.join("log.jsonl")).expect("the log");
    // The first iteration includes one-off allocations: leave it out.
    let mut secs: Vec<f64> = log
        .lines()
        .skip(1)
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["seconds"].as_f64())
        .collect();
    secs.sort_by(|a, b| a.total_cmp(b));
    let median = secs[secs.len() / 2];
    println!(
        "train_step {label}: median {median:.2} s over {} iterations (min {:.2}, max {:.2})",
        secs.len(),
        secs[0],
        secs[secs.len() - 1]
    );
}
