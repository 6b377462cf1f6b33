//! Motion from the command line's inputs, shared by `slr motion`, `slr animate` and `slr demo`
//! (every motion input of the CLI is loaded here): the flags turned into the inputs and options
//! of [`infer::motion`] and [`infer::animation`] (hints or a flow -> (simulation) -> (motion
//! translator) -> renderer), with progress bars.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use infer::{AnimateOptions, AnimationJob, Motion, Renderer, Still, Translation};
use sim::{
    DepthKind, MotionInputs, MotionPaths, MotionRequest, MotionSource, SimOptions, Simulation,
    SurfaceOptions,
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

/// The inputs of `slr animate --flow`: the flow (any format `data` reads), at the photo's size
/// or at the working size `work`, and the optional mask at the photo's size. The flow is
/// animated as it is (no simulation), so it is not part of [`MotionInputs`].
pub fn load_flow(
    flow: &Path,
    mask: Option<&Path>,
    still: &Still,
    work: Option<usize>,
) -> anyhow::Result<(sim::MotionField, Option<sim::Mask>)> {
    let m = data::read_motion(flow)?;
    let ok_sizes = [(still.width, still.height)]
        .into_iter()
        .chain(work.map(|s| (s, s)))
        .collect::<Vec<_>>();
    if !ok_sizes.contains(&(m.width(), m.height())) {
        anyhow::bail!(
            "{}: the flow is {}x{} but the image is {}x{}{}",
            flow.display(),
            m.width(),
            m.height(),
            still.width,
            still.height,
            work.map(|s| format!(" (and the working size {s}x{s})"))
                .unwrap_or_default()
        );
    }
    let mask = mask
        .map(|p| {
            let mask = sim::Mask::load(p)?;
            mask.check_size(still.width, still.height, &p.display().to_string())?;
            anyhow::Ok(mask)
        })
        .transpose()?;
    Ok((m, mask))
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

/// The motion request of the simulation flags, at `size x size` when given.
pub fn request(sim: &SimArgs, size: Option<usize>) -> MotionRequest {
    MotionRequest {
        simulation: match sim.sim {
            SimArg::None => Simulation::None,
            SimArg::Grid2d => Simulation::Grid2d,
            SimArg::Surface => Simulation::Surface,
        },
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
    }
}

/// Runs `work` with a progress bar over the simulation's steps (none without a simulation).
fn simulating<T>(
    request: &MotionRequest,
    work: impl FnOnce(&mut dyn FnMut(usize)) -> infer::Result<T>,
) -> anyhow::Result<T> {
    let steps = request.surface.sim.steps;
    let bar = (request.simulation != Simulation::None && steps > 0)
        .then(|| progress::bar(steps as u64, "simulating"));
    let started = std::time::Instant::now();
    let out = work(&mut |k| {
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

/// The motion of `inputs` (densify, simulate, then the translator when given: see
/// [`infer::motion`]) with a progress bar; the simulation at `size x size` when given.
pub fn motion(
    still: &Still,
    inputs: &MotionInputs,
    sim: &SimArgs,
    size: Option<usize>,
    translation: Option<&Translation>,
    device: &Device,
) -> anyhow::Result<Motion> {
    let request = request(sim, size);
    simulating(&request, |on_step| {
        infer::motion(still, inputs, &request, translation, device, on_step)
    })
}

/// The animation of `inputs` (see [`infer::animation`]), its motion computed with a progress
/// bar.
pub fn animation(
    still: Still,
    inputs: &MotionInputs,
    sim: &SimArgs,
    translation: Option<&Translation>,
    renderer: Renderer,
    opts: AnimateOptions,
    device: &Device,
) -> anyhow::Result<(Motion, AnimationJob)> {
    let request = request(sim, None);
    simulating(&request, |on_step| {
        infer::animation(
            still,
            inputs,
            &request,
            translation,
            renderer,
            opts,
            device,
            on_step,
        )
    })
}

/// The motion translator of `--motion-checkpoint`, when given, at its working size
/// (`--motion-size`, else `size`, else 256).
pub fn translation(
    t: &TranslatorArgs,
    size: Option<usize>,
    device: &Device,
) -> anyhow::Result<Option<Translation>> {
    let Some(path) = &t.motion_checkpoint else {
        return Ok(None);
    };
    let ckpt = crate::commands::locate::open_checkpoint(path)?;
    Ok(Some(Translation {
        net: model::MotionTranslator::load(&ckpt, device)?,
        size: t
            .motion_size
            .or(size)
            .unwrap_or(infer::DEFAULT_NETWORK_SIZE),
        official_hint_scale: t.official_hint_scale,
    }))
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
