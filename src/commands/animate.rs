//! `slr animate`: a photo and its motion -> a seamless loop (mp4, GIF, PNG frames or npy).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use burn::prelude::*;
use infer::{AnimateOptions, Format, Renderer, Still};
pub use infer::{AnimationJob as Job, OutputSpec as Output};
use sim::{Mask, MotionField};

use crate::cli::{AnimateArgs, FormatArg, RendererArg};
use crate::commands::{Given, SIM_FLAGS, hint_motion, motion::check_folder};
use crate::progress;

/// Runs `slr animate`.
pub fn run(args: &AnimateArgs, given: &Given) -> anyhow::Result<ExitCode> {
    let format = match args.format {
        Some(FormatArg::Mp4) => Format::Mp4,
        Some(FormatArg::Gif) => Format::Gif,
        Some(FormatArg::Png) => Format::Png,
        Some(FormatArg::Npy) => Format::Npy,
        None => output_format(&args.out)?,
    };
    if args.flow.is_some() {
        given.refuse(
            &SIM_FLAGS,
            "shape motion made from --hints; with --flow the flow is animated as it is (turn a flow into simulated motion with `slr motion --flow`, then animate its output)",
        )?;
    }
    if args.translator.motion_checkpoint.is_none() {
        given.refuse(&["motion_size"], "only matters with --motion-checkpoint")?;
    }
    check_folder(&args.out)?;
    if args.frames == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    crate::commands::check_fps(args.fps)?;
    crate::commands::check_size(args.size)?;
    crate::commands::check_size_of(args.translator.motion_size, "--motion-size")?;
    let device = crate::commands::device(&args.device)?;
    let still = Still::load(&args.image)?;
    let objects = hint_motion::load_inserts(&args.insert, still.width, still.height)?;
    let edits = layer_edits(args)?;
    let mut size = args.size;
    let renderer = match (args.renderer, &args.checkpoint) {
        (Some(RendererArg::Pixel), Some(_)) => {
            anyhow::bail!("--renderer pixel and --checkpoint exclude each other")
        }
        (Some(RendererArg::Network), None) => {
            anyhow::bail!("--renderer network needs --checkpoint")
        }
        (_, Some(c)) => {
            let ckpt = crate::commands::locate::open_checkpoint(c)?;
            // The working size the checkpoint was trained at, unless --size says otherwise.
            size = size.or(ckpt.option_usize("W"));
            Renderer::Network(model::Generator::load(&ckpt, &device)?)
        }
        (_, None) => Renderer::Pixel,
    };
    let work = match (&renderer, size) {
        (Renderer::Network(_), s) => Some(s.unwrap_or(infer::DEFAULT_NETWORK_SIZE)),
        (Renderer::Pixel, s) => s,
    };
    let opts = AnimateOptions {
        size,
        frames: args.frames,
        speed: args.speed,
        layers: args.layers,
        edits,
        inserts: objects.clone(),
    };
    let job = match (&args.flow, &args.hints) {
        (Some(flow), _) => {
            let (m, mask) = hint_motion::load_flow(flow, args.mask.as_deref(), &still, work)?;
            let motion = translate_flow(args, &still, m, mask.as_ref(), &device)?;
            Job {
                still,
                motion,
                mask,
                renderer,
                opts,
            }
        }
        (None, Some(hints)) => {
            let mask_path = args
                .mask
                .as_ref()
                .expect("clap requires --mask with --hints");
            let photo = still.to_image();
            let mut inputs = hint_motion::load_inputs(
                &args.image,
                photo,
                mask_path,
                Some(hints),
                None,
                &args.sim,
            )?;
            inputs.objects = objects;
            hint_motion::estimate_depth(&mut inputs, &args.sim, &device)?;
            let translation = hint_motion::translation(&args.translator, work, &device)?;
            let (_, job) = hint_motion::animation(
                still,
                &inputs,
                &args.sim,
                translation.as_ref(),
                renderer,
                opts,
                &device,
            )?;
            job
        }
        (None, None) => unreachable!("clap requires --flow or --hints"),
    };
    let written = write_animation(
        &job,
        &[Output {
            path: args.out.clone(),
            format,
            gif_width: None,
        }],
        args.fps,
        &device,
    )?;
    println!(
        "wrote {}",
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(ExitCode::SUCCESS)
}

/// With `--motion-checkpoint` and a flow: the translator refines the flow itself (fluid = the
/// mask, else where the flow moves).
fn translate_flow(
    args: &AnimateArgs,
    still: &Still,
    flow: MotionField,
    mask: Option<&Mask>,
    device: &Device,
) -> anyhow::Result<MotionField> {
    let Some(translation) = hint_motion::translation(&args.translator, args.size, device)? else {
        return Ok(flow);
    };
    let flow = if (flow.width(), flow.height()) == (still.width, still.height) {
        flow
    } else {
        flow.resize_nearest(still.width, still.height)
    };
    let fluid = mask.cloned().unwrap_or_else(|| infer::moving_region(&flow));
    Ok(translation.refine(still, &fluid, &flow, device)?)
}

/// The layer replacements of `--replace-background` / `--replace-fluid`, their textures loaded
/// (a video's first `--frames` frames at most).
fn layer_edits(args: &AnimateArgs) -> anyhow::Result<infer::LayerEdits> {
    let load = |path: &Option<PathBuf>, mix: f32, flag: &str| -> anyhow::Result<_> {
        path.as_ref()
            .map(|p| {
                Ok(infer::Replacement::new(
                    infer::Texture::load(p, args.frames)?,
                    mix,
                    flag,
                )?)
            })
            .transpose()
    };
    if args.replace_background.is_some() || args.replace_fluid.is_some() {
        if args.checkpoint.is_none() {
            anyhow::bail!(
                "--replace-background and --replace-fluid edit the layers of a two-layer network: give --checkpoint (SLR v1); the pixel renderer has no layers to replace"
            );
        }
        for (mix, flag) in [
            (args.background_mix, "--background-mix"),
            (args.fluid_mix, "--fluid-mix"),
        ] {
            if !(0.0..=1.0).contains(&mix) {
                anyhow::bail!("{flag} must be in [0, 1], got {mix}");
            }
        }
    }
    let edits = infer::LayerEdits {
        background: load(
            &args.replace_background,
            args.background_mix,
            "--background-mix",
        )?,
        fluid: load(&args.replace_fluid, args.fluid_mix, "--fluid-mix")?,
    };
    for (path, length) in edits.seams(args.frames) {
        tracing::warn!(
            "{}: {length} frames do not divide the loop's {} frames: the texture jumps back to its first frame where the loop closes",
            path.display(),
            args.frames
        );
    }
    Ok(edits)
}

/// The format `--out`'s extension names: .mp4, .gif, .npy, or none for a folder of PNG frames;
/// any other extension is an error (not a folder named `a.webm`).
pub fn output_format(out: &Path) -> anyhow::Result<Format> {
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
    {
        None => Ok(Format::Png),
        Some(e) if ["mp4", "gif", "npy"].contains(&e.as_str()) => Ok(Format::from_path(out)),
        Some(e) => anyhow::bail!(
            "{}: unknown output extension .{e} (.mp4, .gif, .npy, or a folder without an extension for PNG frames; --format png names a folder that has one)",
            out.display()
        ),
    }
}

/// Renders `job` into `outputs` with a progress bar (see [`infer::write_animation`]).
pub fn write_animation(
    job: &Job,
    outputs: &[Output],
    fps: f64,
    device: &Device,
) -> anyhow::Result<Vec<PathBuf>> {
    let bar = progress::bar(job.opts.frames as u64, "rendering");
    let started = std::time::Instant::now();
    let written = infer::write_animation(job, outputs, fps, device, |_| bar.inc(1))?;
    bar.finish_and_clear();
    tracing::info!(
        seconds_per_frame = started.elapsed().as_secs_f64() / job.opts.frames as f64,
        "rendered"
    );
    Ok(written)
}
