//! Motion from the command line's inputs, shared by `slr motion`, `slr animate` and `slr demo`:
//! hints or a flow -> (simulation) -> (motion translator).

use std::path::{Path, PathBuf};

use burn::prelude::*;
use infer::Still;
use sim::{
    DepthKind, Mask, MotionField, MotionInputs, MotionOutput, MotionPaths, MotionRequest,
    MotionSource, SimOptions, Simulation, SurfaceOptions,
};

use crate::cli::{DepthKindArg, SimArg, SimArgs, TranslatorArgs};
use crate::progress;

/// Loads the inputs of the motion pipeline (`flow` may be any format `data` reads).
pub fn load_inputs(
    image: &Path,
    photo: image::RgbImage,
    mask: &Path,
    hints: Option<&PathBuf>,
    flow: Option<&PathBuf>,
    sim: &SimArgs,
) -> anyhow::Result<MotionInputs> {
    let paths = MotionPaths {
        image: image.to_path_buf(),
        mask: mask.to_path_buf(),
        hints: hints.cloned(),
        flow: flow.cloned(),
        depth: sim.depth.clone(),
        depth_kind: match sim.depth_kind {
            DepthKindArg::Depth => DepthKind::Depth,
            DepthKindArg::Disparity => DepthKind::Disparity,
        },
        obstacles: sim.obstacles.clone(),
        obstacle_depth: sim.obstacle_depth.clone(),
    };
    let flow = flow.map(|p| data::read_motion(p)).transpose()?;
    let mut inputs = MotionInputs::load_with(&paths, photo, flow)?;
    let (w, h) = (inputs.width(), inputs.height());
    if let (Some(sigma), MotionSource::Hints(hints)) = (sim.sigma, &mut inputs.source) {
        hints.sigma = Some(sigma);
        hints.validate(w, h, "--sigma")?;
    }
    Ok(inputs)
}

/// With `--depth-model`: the surface's depth estimated from the photo (in place of a
/// `--depth` file).
pub fn estimate_depth(
    inputs: &mut MotionInputs,
    sim: &SimArgs,
    device: &burn::prelude::Device,
) -> anyhow::Result<()> {
    if let Some(dir) = &sim.depth_model {
        let disparity =
            crate::commands::depth::estimate(dir, &inputs.image, sim.depth_size, device)?;
        inputs.depth = Some(disparity.to_depth()?);
    }
    Ok(())
}

/// Runs the pipeline (densify, simulate) with a progress bar.
pub fn build(
    inputs: &MotionInputs,
    sim: &SimArgs,
    size: Option<usize>,
) -> anyhow::Result<MotionOutput> {
    let simulation = match sim.sim {
        SimArg::None => Simulation::None,
        SimArg::Grid2d => Simulation::Grid2d,
        SimArg::Surface => Simulation::Surface,
    };
    let request = MotionRequest {
        simulation,
        surface: SurfaceOptions {
            sim: SimOptions {
                steps: sim.steps,
                incompressibility: sim.incompressibility,
                flip: sim.flip,
                seed: sim.seed,
            },
            stride: sim.stride,
        },
        size,
        keep_speed: !sim.keep_sim_speed,
    };
    let bar = (simulation != Simulation::None && sim.steps > 0)
        .then(|| progress::bar(sim.steps as u64, "simulating"));
    let started = std::time::Instant::now();
    let out = sim::build_motion(inputs, &request, &mut |k| {
        if let Some(b) = &bar {
            b.set_position(k as u64);
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    tracing::info!(seconds = started.elapsed().as_secs_f64(), "motion computed");
    Ok(out)
}

/// Applies the motion translator when `--motion-checkpoint` is given: the refined motion at
/// the translator's working size (`--motion-size`, else `size`, else 256), in pixels per frame
/// at that size. `motion` and `fluid` are at the photo's size.
pub fn translate(
    t: &TranslatorArgs,
    still: &Still,
    fluid: &Mask,
    motion: &MotionField,
    size: Option<usize>,
    device: &Device,
) -> anyhow::Result<Option<MotionField>> {
    let Some(path) = &t.motion_checkpoint else {
        return Ok(None);
    };
    let w = t
        .motion_size
        .or(size)
        .unwrap_or(infer::DEFAULT_NETWORK_SIZE);
    let ckpt = crate::commands::locate::open_checkpoint(path)?;
    let net = model::MotionTranslator::load(&ckpt, device)?;
    let refined =
        infer::refine_motion(&net, still, fluid, motion, w, t.official_hint_scale, device)?;
    Ok(Some(refined))
}

/// The objects of `--insert`, `--at` and `--insert-scale`, placed on a `width x height` photo.
pub fn load_inserts(
    args: &crate::cli::InsertArgs,
    width: usize,
    height: usize,
) -> anyhow::Result<Vec<sim::InsertedObject>> {
    let n = args.objects.len();
    if args.at.len() != n {
        anyhow::bail!(
            "--insert and --at go in pairs: {n} --insert, {} --at (each object needs its place, X,Y in photo pixels)",
            args.at.len()
        );
    }
    if !(args.scale.is_empty() || args.scale.len() == 1 || args.scale.len() == n) {
        anyhow::bail!(
            "--insert-scale: give one value for all objects or one per --insert ({n}), not {}",
            args.scale.len()
        );
    }
    if n == 0 && !args.scale.is_empty() {
        anyhow::bail!("--insert-scale scales objects of --insert, and none is given");
    }
    args.objects
        .iter()
        .zip(&args.at)
        .enumerate()
        .map(|(k, (path, at))| {
            let scale = match args.scale.as_slice() {
                [] => 1.0,
                [s] => *s,
                all => all[k],
            };
            Ok(sim::InsertedObject::load(
                path,
                (at.0, at.1),
                scale,
                (width, height),
            )?)
        })
        .collect()
}
