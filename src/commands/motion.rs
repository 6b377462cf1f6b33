//! `slr motion`: hints or flow -> (simulation) -> (motion translator) -> motion file and picture.

use std::process::ExitCode;

use sim::VizOptions;

use crate::cli::MotionArgs;
use crate::commands::{Given, hint_motion};

/// Converts the options, runs the pipeline and writes the outputs.
pub fn run(args: &MotionArgs, given: &Given) -> anyhow::Result<ExitCode> {
    if args.translator.motion_checkpoint.is_none() {
        given.refuse(
            &["motion_size"],
            "only matters with --motion-checkpoint (the motion translator)",
        )?;
        if args.sim.depth_model.is_none() {
            given.refuse(
                &["device"],
                "only matters with --motion-checkpoint or --depth-model; without them no network runs",
            )?;
        }
    }
    check_output(&args.out, &["flo", "npy"], "--out")?;
    crate::commands::check_size(args.size)?;
    crate::commands::check_size_of(args.translator.motion_size, "--motion-size")?;
    if let Some(v) = &args.viz {
        check_output(v, &["png"], "--viz")?;
    }
    let photo = formats::image_io::open_rgb(&args.image)?;
    let objects = hint_motion::load_inserts(
        &args.insert,
        photo.width() as usize,
        photo.height() as usize,
    )?;
    let mut inputs = hint_motion::load_inputs(
        &args.image,
        photo,
        &args.mask,
        args.hints.as_ref(),
        args.flow.as_ref(),
        &args.sim,
    )?;
    inputs.objects = objects;
    let device = crate::commands::device(&args.device)?;
    hint_motion::estimate_depth(&mut inputs, &args.sim, &device)?;
    let translation = hint_motion::translation(&args.translator, args.size, &device)?;
    let still = infer::Still::from_image(&inputs.image);
    // The translator refines the motion at the photo's size; --size is then the output's size.
    let m = hint_motion::motion(
        &still,
        &inputs,
        &args.sim,
        if translation.is_some() {
            None
        } else {
            args.size
        },
        translation.as_ref(),
        &device,
    )?;
    let mut motion = m.animated().clone();
    let mut fluid = m.fluid().clone();
    if m.refined.is_some() {
        let (w, h) = args
            .size
            .map(|s| (s, s))
            .unwrap_or((inputs.width(), inputs.height()));
        if (motion.width(), motion.height()) != (w, h) {
            motion = motion.resize_bilinear(w, h);
        }
        fluid = fluid.resize_nearest(w, h);
    }
    sim::write_flow(&args.out, &motion)?;
    if let Some(viz) = &args.viz {
        let photo = if motion.width() == inputs.width() && motion.height() == inputs.height() {
            inputs.image.clone()
        } else {
            image::imageops::resize(
                &inputs.image,
                motion.width() as u32,
                motion.height() as u32,
                image::imageops::FilterType::Triangle,
            )
        };
        let opts = VizOptions::arrows_for(motion.width(), motion.height());
        sim::save_flow_png(viz, &motion, Some(&photo), Some(&fluid), &opts)?;
    }
    println!(
        "wrote {} ({}x{}, mean speed {:.3} px/frame, max {:.3}){}",
        args.out.display(),
        motion.width(),
        motion.height(),
        motion.mean_speed(Some(&fluid)),
        motion.max_speed(),
        args.viz
            .as_ref()
            .map(|v| format!(" and {}", v.display()))
            .unwrap_or_default()
    );
    Ok(ExitCode::SUCCESS)
}

/// Checks an output path before any work: a known extension and an existing folder.
pub fn check_output(path: &std::path::Path, extensions: &[&str], flag: &str) -> anyhow::Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !extensions.contains(&ext.as_str()) {
        anyhow::bail!(
            "{}: {flag} must end in .{}",
            path.display(),
            extensions.join(" or .")
        );
    }
    check_folder(path)
}

/// Checks that the folder of an output path exists.
pub fn check_folder(path: &std::path::Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.is_dir()
    {
        anyhow::bail!(
            "{}: the folder {} does not exist",
            path.display(),
            dir.display()
        );
    }
    Ok(())
}
