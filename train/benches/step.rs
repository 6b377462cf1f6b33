//! Seconds per training iteration of stage 3 with the official loss stack (L1 + 10 x VGG19
//! perceptual + hinge GAN with feature matching + the alpha terms, `configs/joint.toml`), batch
//! 1, W = 256, on the CPU backend; VGG19 with random weights (timing only). A second, labelled
//! row times the cheaper deviation with LPIPS AlexNet's taps as the perceptual network (when
//! the shared LPIPS weights are present). Median of the per-iteration times the run logs
//! (`cargo bench -p train --bench step`; `SLR_BENCH_ITERS` sets the iterations, default 6, at
//! least 2; the first, with its one-off allocations, is not counted; `RUST_LOG=train=debug`
//! prints the parts of each step). `SLR_BENCH_CONFIG=configs/cpu-fluid.toml` times a preset's
//! step instead (its stage, size, batch and loss terms; no validation).

use burn::prelude::*;
use train::bench::{StepBench, time_steps};
use train::{PerceptualNet, RANDOM_PERCEPTUAL, TrainConfig};

fn main() {
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_default_env() {
        tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .init();
    }
    let iterations: usize = std::env::var("SLR_BENCH_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6)
        .max(2)
        - 1;
    // A relative path is read from the workspace root (cargo runs benches in `train/`).
    let load =
        |p: &std::path::Path| TrainConfig::load(&data::repo_root().join(p)).expect("the preset");
    let rows: Vec<(String, TrainConfig, Option<std::path::PathBuf>)> =
        match std::env::var_os("SLR_BENCH_CONFIG") {
            Some(p) => {
                let c = load(p.as_ref());
                let weights = match c.perceptual_net {
                    PerceptualNet::Vgg19 => Some(RANDOM_PERCEPTUAL.into()),
                    PerceptualNet::Alex => {
                        data::shared_path("weights/lpips_alex_v0.1.safetensors").ok()
                    }
                    PerceptualNet::None => None,
                };
                let c = if weights.is_none() && c.perceptual_net == PerceptualNet::Alex {
                    TrainConfig {
                        perceptual_net: PerceptualNet::None,
                        ..c
                    }
                } else {
                    c
                };
                vec![(p.to_string_lossy().into_owned(), c, weights)]
            }
            None => {
                let official = TrainConfig {
                    batch: 1,
                    ..load("configs/joint.toml".as_ref())
                };
                let mut rows = vec![(
                    "official stack (VGG19, random weights)".to_string(),
                    official.clone(),
                    Some(RANDOM_PERCEPTUAL.into()),
                )];
                if let Ok(alex) = data::shared_path("weights/lpips_alex_v0.1.safetensors") {
                    rows.push((
                        "deviation: LPIPS AlexNet taps instead of VGG19".into(),
                        TrainConfig {
                            perceptual_net: PerceptualNet::Alex,
                            ..official
                        },
                        Some(alex),
                    ));
                }
                rows
            }
        };
    for (label, config, perceptual_weights) in rows {
        let mut secs = time_steps(&StepBench {
            config: config.clone(),
            perceptual_weights,
            devices: vec![Device::flex().autodiff()],
            iterations,
        })
        .expect("the run");
        secs.sort_by(|a, b| a.total_cmp(b));
        let median = secs[secs.len() / 2];
        println!(
            "train_step {:?} W={} batch={} [{label}]: median {median:.2} s over {} iterations (min {:.2}, max {:.2})",
            config.stage,
            config.size,
            config.batch,
            secs.len(),
            secs[0],
            secs[secs.len() - 1]
        );
    }
}
