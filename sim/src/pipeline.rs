//! The motion pipeline of `slr motion`: inputs -> dense initial motion -> simulation -> flow.

use std::path::{Path, PathBuf};

use image::RgbImage;

use crate::{
    DepthKind, DepthMap, Error, FluidRegion, Hints, Mask, MotionField, Result, SurfaceOptions,
    simulate_2d, simulate_surface,
};

/// Which simulation evolves the initial motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Simulation {
    /// None: the initial motion as it is.
    None,
    /// The 2D grid simulation on the image plane.
    Grid2d,
    /// The 2.5D surface-only simulation on a mesh from depth.
    #[default]
    Surface,
}

/// Where the initial motion comes from.
#[derive(Clone, Debug)]
pub enum MotionSource {
    /// Sparse hints, densified inside the fluid.
    Hints(Hints),
    /// A dense flow (pixels per frame at the image's resolution).
    Flow(MotionField),
}

/// Everything the pipeline reads, loaded and checked against the image size.
#[derive(Clone, Debug)]
pub struct MotionInputs {
    /// The photo.
    pub image: RgbImage,
    /// The fluid mask.
    pub mask: Mask,
    /// Obstacles (rocks, piers, inserted objects): solid boundaries.
    pub obstacles: Option<Mask>,
    /// The initial motion.
    pub source: MotionSource,
    /// Depth of the fluid surface (for the surface simulation); `None` = ground-plane prior.
    pub depth: Option<DepthMap>,
    /// Depth of the obstacles: where an obstacle lies behind the water surface it is submerged
    /// and does not block the flow. `None` = every obstacle pixel blocks.
    pub obstacle_depth: Option<DepthMap>,
    /// Inserted objects: solid where their alpha is at least one half, whatever the depth
    /// (they stand in front of the water; see [`crate::InsertedObject`]).
    pub objects: Vec<crate::InsertedObject>,
}

/// File paths of the pipeline's inputs.
#[derive(Clone, Debug, Default)]
pub struct MotionPaths {
    /// The photo (PNG/JPEG).
    pub image: PathBuf,
    /// The fluid mask (PNG).
    pub mask: PathBuf,
    /// Hints JSON (exclusive with `flow`).
    pub hints: Option<PathBuf>,
    /// A flow file `.flo` / `.npy` (exclusive with `hints`).
    pub flow: Option<PathBuf>,
    /// Depth map (PNG 8/16-bit or `.npy`).
    pub depth: Option<PathBuf>,
    /// What the depth values mean.
    pub depth_kind: DepthKind,
    /// Obstacle mask (PNG).
    pub obstacles: Option<PathBuf>,
    /// Depth of the obstacles (PNG or `.npy`, same kind as `depth`).
    pub obstacle_depth: Option<PathBuf>,
}

fn name(p: &Path) -> String {
    p.display().to_string()
}

impl MotionInputs {
    /// Loads every input and checks sizes and values, naming the file at fault.
    pub fn load(paths: &MotionPaths) -> Result<Self> {
        Self::load_with(paths, formats::image_io::open_rgb(&paths.image)?, None)
    }

    /// As [`load`](Self::load), with the photo already decoded and, optionally, the flow of
    /// `paths.flow` already read (for formats this crate does not read, such as `_motion.pth`).
    pub fn load_with(
        paths: &MotionPaths,
        image: RgbImage,
        flow: Option<MotionField>,
    ) -> Result<Self> {
        let (w, h) = (image.width() as usize, image.height() as usize);
        let mask = Mask::load(&paths.mask)?;
        mask.check_size(w, h, &name(&paths.mask))?;
        if mask.count() == 0 {
            return Err(Error::invalid(
                name(&paths.mask),
                "the fluid mask is empty (no pixel set)",
            ));
        }
        let obstacles = match &paths.obstacles {
            Some(p) => {
                let o = Mask::load(p)?;
                o.check_size(w, h, &name(p))?;
                Some(o)
            }
            None => None,
        };
        let source = match (&paths.hints, &paths.flow) {
            (Some(p), None) => {
                let hints = Hints::load(p)?;
                hints.validate(w, h, &name(p))?;
                MotionSource::Hints(hints)
            }
            (None, Some(p)) => {
                let flow = match flow {
                    Some(f) => f,
                    None => crate::read_flow(p)?,
                };
                flow.check_size(w, h, &name(p))?;
                flow.check_finite(&name(p))?;
                MotionSource::Flow(flow)
            }
            _ => {
                return Err(Error::invalid(
                    "motion",
                    "give exactly one of hints or a flow file",
                ));
            }
        };
        let fluid = match &obstacles {
            Some(o) => mask.minus(o),
            None => mask.clone(),
        };
        let load_depth = |p: &Path| DepthMap::load(p, paths.depth_kind)?.resized_to(w, h, &name(p));
        let depth = match &paths.depth {
            Some(p) => {
                let d = load_depth(p)?;
                d.check_positive(&fluid, &name(p))?;
                Some(d)
            }
            None => None,
        };
        let obstacle_depth = match &paths.obstacle_depth {
            Some(p) => {
                let Some(o) = &obstacles else {
                    return Err(Error::invalid(
                        name(p),
                        "an obstacle depth needs an obstacle mask",
                    ));
                };
                let d = load_depth(p)?;
                d.check_positive(o, &name(p))?;
                Some(d)
            }
            None => None,
        };
        Ok(Self {
            image,
            mask,
            obstacles,
            source,
            depth,
            obstacle_depth,
            objects: Vec::new(),
        })
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.image.width() as usize
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.image.height() as usize
    }
}

/// How to turn the inputs into motion.
#[derive(Clone, Debug)]
pub struct MotionRequest {
    /// The simulation to run.
    pub simulation: Simulation,
    /// Its options (the 2D simulation uses `surface.sim`).
    pub surface: SurfaceOptions,
    /// Work and output at `size x size` instead of the image's resolution: masks resized with
    /// nearest lookup, hints and flows scaled per axis.
    pub size: Option<usize>,
    /// Keep the user's overall speed: scale the simulated motion so that its mean speed over
    /// the fluid equals the initial motion's. The simulation then decides how the speed is
    /// distributed (perspective, obstacles, incompressibility) and the hints how fast the water
    /// is. Without it, a perspective-inconsistent initial motion (equal image speeds near and
    /// far) can come out several times faster near the camera.
    pub keep_speed: bool,
}

impl Default for MotionRequest {
    fn default() -> Self {
        Self {
            simulation: Simulation::default(),
            surface: SurfaceOptions::default(),
            size: None,
            keep_speed: true,
        }
    }
}

/// The result of the pipeline, at the working resolution.
#[derive(Clone, Debug)]
pub struct MotionOutput {
    /// The motion, pixels per frame, zero outside the fluid and inside obstacles.
    pub motion: MotionField,
    /// The fluid region it was computed on (mask minus blocking obstacles).
    pub region: FluidRegion,
}

/// Runs the pipeline: densify the hints (or take the flow), run the simulation, and return the
/// motion at the working resolution. `on_step(k)` is called after each simulation step.
pub fn build_motion(
    inputs: &MotionInputs,
    request: &MotionRequest,
    on_step: &mut dyn FnMut(usize),
) -> Result<MotionOutput> {
    request.surface.sim.validate()?;
    if request.surface.stride == Some(0) {
        return Err(Error::invalid(
            "--stride",
            "the mesh vertex spacing must be at least 1 pixel",
        ));
    }
    let (w0, h0) = (inputs.width(), inputs.height());
    let (w, h) = match request.size {
        Some(s) => {
            crate::check_working_size(s, "--size")?;
            (s, s)
        }
        None => (w0, h0),
    };
    let resized = (w, h) != (w0, h0);
    let mask = if resized {
        inputs.mask.resize_nearest(w, h)
    } else {
        inputs.mask.clone()
    };
    let obstacles = inputs.obstacles.as_ref().map(|o| {
        if resized {
            o.resize_nearest(w, h)
        } else {
            o.clone()
        }
    });
    // A depth must fit the photo (aspect within 2%); the working size may stretch both alike.
    let (pw, ph) = (inputs.width(), inputs.height());
    let resize_depth =
        |d: &DepthMap| Ok::<_, crate::Error>(d.resized_to(pw, ph, "depth")?.resampled_to(w, h));
    let depth = inputs.depth.as_ref().map(resize_depth).transpose()?;
    let camera = crate::Camera::for_image(w, h);
    let surface_depth = match &depth {
        Some(d) => d.clone(),
        None => DepthMap::ground_plane(&mask, &camera),
    };
    // Obstacles behind the water surface are submerged: they do not block.
    let blocking = match (&obstacles, &inputs.obstacle_depth) {
        (Some(o), Some(od)) => {
            let od = resize_depth(od)?;
            Some(Mask::from_fn(w, h, |x, y| {
                o.get(x, y) && od.get(x, y) < surface_depth.get(x, y)
            }))
        }
        (o, _) => o.clone(),
    };
    // Inserted objects block wherever they are solid (placed on the photo, then resized).
    let blocking = match crate::solid_mask(&inputs.objects, None, w0, h0) {
        Some(solid) => {
            let solid = if resized {
                solid.resize_nearest(w, h)
            } else {
                solid
            };
            Some(Mask::from_fn(w, h, |x, y| {
                solid.get(x, y) || blocking.as_ref().is_some_and(|b| b.get(x, y))
            }))
        }
        None => blocking,
    };
    let region = FluidRegion::new(&mask, blocking.as_ref())?;
    let initial = match &inputs.source {
        MotionSource::Hints(hints) => {
            let hints = if resized {
                hints.rescaled((w0, h0), (w, h))
            } else {
                hints.clone()
            };
            for (k, hint) in hints.hints.iter().enumerate() {
                let (x, y) = (hint.x.round() as i64, hint.y.round() as i64);
                if !region.fluid().get_signed(x, y) {
                    tracing::warn!(
                        hint = k,
                        x = hint.x,
                        y = hint.y,
                        "hint lies outside the fluid; it still steers the motion inside"
                    );
                }
            }
            hints.densify(region.fluid())
        }
        MotionSource::Flow(flow) => {
            let mut f = if resized {
                flow.resize_nearest(w, h)
            } else {
                flow.clone()
            };
            f.restrict_to(region.fluid());
            f
        }
    };
    check_speed(&initial, &inputs.source, (w, h))?;
    let initial_speed = initial.mean_speed(Some(region.fluid()));
    let mut motion = match request.simulation {
        Simulation::None => initial,
        Simulation::Grid2d => simulate_2d(&initial, &region, &request.surface.sim, on_step)?,
        Simulation::Surface => {
            simulate_surface(&initial, &region, &surface_depth, &request.surface, on_step)?
        }
    };
    motion.restrict_to(region.fluid());
    motion.check_finite("simulated motion")?;
    let speed = motion.mean_speed(Some(region.fluid()));
    if request.keep_speed && request.simulation != Simulation::None && speed > 0.0 {
        let s = initial_speed / speed;
        tracing::debug!(factor = s, "mean speed kept");
        motion.scale(s, s);
        motion.check_finite("simulated motion")?;
    }
    Ok(MotionOutput { motion, region })
}

/// The fastest motion the pipeline takes, pixels per frame: the image's larger side. Water
/// that crosses the whole picture in one frame is no input a photo animates, and such speeds
/// (1e20 from a typo) would make the simulation's work unbounded or its numbers overflow.
pub fn max_motion_speed(width: usize, height: usize) -> f32 {
    width.max(height) as f32
}

/// Refuses an initial motion faster than [`max_motion_speed`], naming its source.
fn check_speed(initial: &MotionField, source: &MotionSource, (w, h): (usize, usize)) -> Result<()> {
    let (fastest, limit) = (initial.max_speed(), max_motion_speed(w, h));
    if fastest.is_finite() && fastest <= limit {
        return Ok(());
    }
    let what = match source {
        MotionSource::Hints(_) => "hints",
        MotionSource::Flow(_) => "flow",
    };
    Err(Error::invalid(
        what,
        format!(
            "the motion reaches {fastest:.4e} px per frame at {w}x{h}, more than the image's \
             size ({limit} px) per frame"
        ),
    ))
}
