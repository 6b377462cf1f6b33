//! `slr train`.

use std::process::ExitCode;

use train::{Stage, TrainConfig, TrainOptions};

use crate::cli::{StageArg, TrainArgs};

/// Runs `slr train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<ExitCode> {
    let device = model::device_named(&args.device)?.autodiff();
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
