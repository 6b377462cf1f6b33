//! `slr motion`: hints or flow -> (simulation) -> motion file and picture.

use std::process::ExitCode;

use sim::{DepthKind, MotionInputs, MotionPaths, MotionRequest, MotionSource, SimOptions, Simulation, SurfaceOptions, VizOptions};

use crate::cli::{DepthKindArg, MotionArgs, SimArg};
use crate::progress;

/// Converts the options, runs the pipeline and writes the outputs.
pub fn run(args: &MotionArgs) -> anyhow::Result<ExitCode> {
    let paths = MotionPaths {
        image: args.image.clone(),
        mask: args.mask.clone(),
        hints: args.hints.clone(),
        flow: args.flow.clone(),
        depth: args.depth.clone(),
        depth_kind: match args.depth_kind {
            DepthKindArg::Depth => DepthKind::Depth,
            DepthKindArg::Disparity => DepthKind::Disparity,
        },
        obstacles: args.obstacles.clone(),
        obstacle_depth: args.obstacle_depth.clone(),
    };
    check_output(&args.out, &["flo", "npy"], "--out")?;
    if let Some(v) = &args.viz {
        check_output(v, &["png"], "--viz")?;
    }
    let mut inputs = MotionInputs::load(&paths)?;
    let (w, h) = (inputs.width(), inputs.height());
    if let (Some(sigma), MotionSource::Hints(hints)) = (args.sigma, &mut inputs.source) {
        hints.sigma = Some(sigma);
        hints.validate(w, h, "--sigma")?;
    }
    let simulation = match args.sim {
        SimArg::None => Simulation::None,
        SimArg::Grid2d => Simulation::Grid2d,
        SimArg::Surface => Simulation::Surface,
    };
    let request = MotionRequest {
        simulation,
        surface: SurfaceOptions {
            sim: SimOptions { steps: args.steps, incompressibility: args.incompressibility, flip: args.flip, seed: args.seed },
            stride: args.stride,
        },
        size: args.size,
        keep_speed: !args.keep_sim_speed,
    };
    let bar = (simulation != Simulation::None && args.steps > 0).then(|| progress::bar(args.steps as u64, "simulating"));
    let started = std::time::Instant::now();
    let out = sim::build_motion(&inputs, &request, &mut |k| {
        if let Some(b) = &bar {
            b.set_position(k as u64);
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    tracing::info!(seconds = started.elapsed().as_secs_f64(), "motion computed");
    let motion = &out.motion;
    sim::write_flow(&args.out, motion)?;
    if let Some(viz) = &args.viz {
        let photo = if motion.width() == inputs.width() && motion.height() == inputs.height() {
            inputs.image.clone()
        } else {
            image::imageops::resize(&inputs.image, motion.width() as u32, motion.height() as u32, image::imageops::FilterType::Triangle)
        };
        let spacing = (motion.width().max(motion.height()) / 24).max(12);
        let opts = VizOptions { arrow_spacing: Some(spacing), ..VizOptions::default() };
        sim::save_flow_png(viz, motion, Some(&photo), Some(out.region.fluid()), &opts)?;
    }
    println!(
        "wrote {} ({}x{}, mean speed {:.3} px/frame, max {:.3}){}",
        args.out.display(),
        motion.width(),
        motion.height(),
        motion.mean_speed(Some(out.region.fluid())),
        motion.max_speed(),
        args.viz.as_ref().map(|v| format!(" and {}", v.display())).unwrap_or_default()
    );
    Ok(ExitCode::SUCCESS)
}

/// Checks an output path before any work: a known extension and an existing folder.
fn check_output(path: &std::path::Path, extensions: &[&str], flag: &str) -> anyhow::Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !extensions.contains(&ext.as_str()) {
        anyhow::bail!("{}: {flag} must end in .{}", path.display(), extensions.join(" or ."));
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.is_dir()
    {
        anyhow::bail!("{}: the folder {} does not exist", path.display(), dir.display());
    }
    Ok(())
}
