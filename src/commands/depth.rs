//! `slr depth`: a photo's relative inverse depth with Depth Anything, and `--depth-model` on
//! the commands that simulate.

use std::path::Path;
use std::process::ExitCode;

use burn::prelude::*;

use crate::cli::DepthArgs;
use crate::commands::motion::check_output;

/// Runs `slr depth`.
pub fn run(args: &DepthArgs) -> anyhow::Result<ExitCode> {
    check_output(&args.out, &["npy", "png"], "--out")?;
    if let Some(v) = &args.viz {
        check_output(v, &["png"], "--viz")?;
    }
    let device = crate::commands::device(&args.device)?;
    let photo = formats::image_io::open_rgb(&args.image)?;
    let disparity = estimate(&args.depth_model, &photo, args.size, &device)?;
    disparity.write(&args.out)?;
    if let Some(v) = &args.viz {
        formats::image_io::save_png(v, &disparity.picture())?;
    }
    let (lo, hi) = disparity.range();
    println!(
        "wrote {} ({}x{}, relative inverse depth {lo:.4} .. {hi:.4}: read it with --depth-kind disparity){}",
        args.out.display(),
        disparity.width,
        disparity.height,
        args.viz
            .as_ref()
            .map(|v| format!(" and {}", v.display()))
            .unwrap_or_default()
    );
    Ok(ExitCode::SUCCESS)
}

/// Loads the model folder `dir` and runs it on `photo` (with a spinner: the network takes
/// seconds on a CPU).
pub fn estimate(
    dir: &Path,
    photo: &image::RgbImage,
    size: usize,
    device: &Device,
) -> anyhow::Result<infer::Disparity> {
    if size == 0 {
        anyhow::bail!("--depth-size must be at least 1");
    }
    let net = model::depth::DepthAnything::open(dir, device)?;
    let spinner = crate::progress::spinner("estimating depth");
    let started = std::time::Instant::now();
    let disparity = infer::Disparity::estimate(&net, photo, size, device)?;
    spinner.finish_and_clear();
    tracing::info!("depth in {:.2} s", started.elapsed().as_secs_f64());
    Ok(disparity)
}
