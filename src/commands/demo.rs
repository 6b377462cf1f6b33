//! `slr demo`: the bundled example, animated end to end.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use infer::{AnimateOptions, Format, Renderer, Still};

use crate::cli::{DemoArgs, SimArgs};
use crate::commands::{animate, hint_motion};

/// The bundled example folder: next to the executable's source tree, or `$SLR_EXAMPLES`.
pub fn examples_dir() -> anyhow::Result<PathBuf> {
    let candidates = [
        std::env::var_os("SLR_EXAMPLES").map(PathBuf::from),
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("examples")),
        Some(PathBuf::from("examples")),
    ];
    candidates
        .into_iter()
        .flatten()
        .find(|d| d.join("chenonceau.jpg").is_file())
        .ok_or_else(|| anyhow::anyhow!("the bundled examples folder was not found (set SLR_EXAMPLES to the repository's examples/)"))
}

#[derive(Parser)]
struct SimOnly {
    #[command(flatten)]
    sim: SimArgs,
}

/// Runs the demo: surface simulation of the example's hints, then the pixel renderer (or the
/// checkpoint), written as demo.mp4 (full size) and demo.gif (at most 512 px wide).
pub fn run(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    if !args.out.is_dir() {
        anyhow::bail!("{}: the output folder does not exist", args.out.display());
    }
    crate::commands::check_size(args.size)?;
    if args.frames == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    let ex = examples_dir()?;
    let device = crate::commands::device(&args.device)?;
    let image = ex.join("chenonceau.jpg");
    let photo = formats::image_io::open_rgb(&image)?;
    let still = Still::from_image(&photo);
    let mut sim_args = SimOnly::parse_from(["demo"]).sim;
    sim_args.obstacles = Some(ex.join("chenonceau_obstacles.png"));
    let inputs = hint_motion::load_inputs(
        &image,
        photo,
        &ex.join("chenonceau_mask.png"),
        Some(&ex.join("chenonceau_hints.json")),
        None,
        &sim_args,
    )?;
    let mut size = args.size;
    let renderer = match &args.checkpoint {
        Some(c) => {
            let ckpt = crate::commands::locate::open_checkpoint(c)?;
            size = size.or(ckpt.option_usize("W"));
            Renderer::Network(model::Generator::load(&ckpt, &device)?)
        }
        None => Renderer::Pixel,
    };
    let opts = AnimateOptions {
        size,
        frames: args.frames,
        ..Default::default()
    };
    let (_, job) =
        hint_motion::animation(still, &inputs, &sim_args, None, renderer, opts, &device)?;
    // The GIF at most 512 px wide: a full-size 60-frame GIF of the example is ~30 MB.
    let outputs = [
        animate::Output {
            path: args.out.join("demo.mp4"),
            format: Format::Mp4,
            gif_width: None,
        },
        animate::Output {
            path: args.out.join("demo.gif"),
            format: Format::Gif,
            gif_width: Some(512),
        },
    ];
    let written = animate::write_animation(&job, &outputs, infer::DEFAULT_FPS, &device)?;
    for p in &written {
        println!(
            "wrote {}",
            std::fs::canonicalize(p)
                .unwrap_or_else(|_| p.clone())
                .display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
