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
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_run_dir(config.stage.name()));
    let opts = TrainOptions {
        config,
        dataset: super::prepare::kind(args.dataset),
        root: args.root.clone(),
        init: args.init.clone(),
        resume: args.resume,
        overwrite: args.overwrite,
        max_iters: args.max_iters,
        out: out.clone(),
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

/// `runs/<stage>-<UTC date>-<time>`: each new run gets its own folder.
fn default_run_dir(stage: &str) -> std::path::PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rest) = (secs / 86_400, secs % 86_400);
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm, proleptic Gregorian).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    std::path::PathBuf::from("runs").join(format!(
        "{stage}-{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    ))
}
