//! `slr metrics`: the paper's metrics for one image pair.

use std::path::PathBuf;
use std::process::ExitCode;

use burn::prelude::*;
use infer::MetricNet;

use crate::cli::{LpipsArgs, MetricsArgs};

/// Resolves the LPIPS weights: the flag, `$SLR_LPIPS_WEIGHTS`, or the shared folder's copy.
fn lpips_weights(flag: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    if let Some(p) = flag {
        return Ok(p.clone());
    }
    if let Some(p) = std::env::var_os("SLR_LPIPS_WEIGHTS").filter(|p| !p.is_empty()) {
        return Ok(PathBuf::from(p));
    }
    data::shared_path("weights/lpips_alex_v0.1.safetensors")
        .map_err(|e| anyhow::anyhow!("LPIPS weights: {e}; name them with --lpips-weights"))
}

/// The metric network from the flags: the official AlexNet + heads pair, or one weights file.
pub fn metric_net(args: &LpipsArgs, device: &Device) -> anyhow::Result<MetricNet> {
    Ok(match (&args.alexnet, &args.lpips_heads) {
        (Some(a), Some(h)) => MetricNet::load_official(a, h, device)?,
        _ => MetricNet::load(&lpips_weights(&args.lpips_weights)?, device)?,
    })
}

/// Loads the network, computes the metrics and prints them.
pub fn run(args: &MetricsArgs) -> anyhow::Result<ExitCode> {
    let device = crate::commands::device(&args.device)?;
    let net = metric_net(&args.lpips, &device)?;
    let m = net.evaluate_files(&args.pred, &args.gt, &device)?;
    if args.json {
        println!("{}", serde_json::to_string(&m)?);
    } else {
        println!("| lpips | lpips_slr | psnr (dB) | ssim |\n|---|---|---|---|");
        println!(
            "| {:.4} | {:.4} | {:.3} | {:.4} |",
            m.lpips, m.lpips_slr, m.psnr, m.ssim
        );
    }
    Ok(ExitCode::SUCCESS)
}
