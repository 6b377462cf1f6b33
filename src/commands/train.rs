//! `slr train`.

use std::process::ExitCode;

use burn::prelude::*;
use train::{Stage, TrainConfig, TrainOptions};

use crate::cli::{StageArg, TrainArgs};

/// Runs `slr train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<ExitCode> {
    if args.device != "cpu" {
        anyhow::bail!(
            "--device {}: this build trains on the CPU backend only (--device cpu)",
            args.device
        );
    }
    if args.devices != 1 {
        anyhow::bail!(
            "--devices {}: data-parallel training is not available in this build; use --devices 1",
            args.devices
        );
    }
    let mut config = TrainConfig::load(&args.config)?;
    config.stage = match args.stage {
        StageArg::Fluid => Stage::Fluid,
        StageArg::Background => Stage::Background,
        StageArg::Joint => Stage::Joint,
    };
    let opts = TrainOptions {
        config,
        dataset: super::prepare::kind(args.dataset),
        root: args.root.clone(),
        init: args.init.clone(),
        resume: args.resume,
        max_iters: args.max_iters,
        out: args.out.clone(),
        perceptual_weights: args.perceptual.clone(),
        device: Device::flex().autodiff(),
        progress: true,
    };
    let summary = train::train(&opts)?;
    println!(
        "{} iterations; validation L1 {:.4} -> {:.4}; checkpoint: {}",
        summary.iterations,
        summary.validation.0,
        summary.validation.1,
        summary.checkpoint.join("generator.safetensors").display()
    );
    Ok(ExitCode::SUCCESS)
}
