//! `slr train`.

use std::process::ExitCode;

use train::{Stage, TrainConfig, TrainOptions};

use crate::cli::{StageArg, TrainArgs};

/// Runs `slr train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<ExitCode> {
    // `--devices N`: data parallel over N devices (the first is the main one).
    let mut devices = model::devices_named(&args.device, args.devices)?
        .into_iter()
        .map(|d| d.autodiff());
    let device = devices.next().expect("at least one device");
    let replicas: Vec<_> = devices.collect();
    let mut config = TrainConfig::load(&args.config)?;
    config.stage = match args.stage {
        StageArg::Fluid => Stage::Fluid,
        StageArg::Background => Stage::Background,
        StageArg::Joint => Stage::Joint,
        StageArg::Motion => Stage::Motion,
        StageArg::Finetune => Stage::Finetune,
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
        device,
        replicas,
        progress: true,
    };
    let summary = train::train(&opts)?;
    println!(
        "{} iterations; validation {} {:.4} -> {:.4}; checkpoint: {}",
        summary.iterations,
        if opts.config.stage == Stage::Motion {
            "EPE"
        } else {
            "L1"
        },
        summary.validation.0,
        summary.validation.1,
        summary.checkpoint.join("generator.safetensors").display()
    );
    Ok(ExitCode::SUCCESS)
}
