//! Options several subcommands share: the device, the simulation, inserted objects, the
//! motion translator, LPIPS weights, dataset layouts and shards.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

/// The compute backend of a command that runs a network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DeviceArg {
    /// Burn's flex backend with slr's native CPU kernels.
    Cpu,
    /// wgpu (Vulkan, Metal, DX12): needs a build with the `wgpu` feature.
    Wgpu,
    /// NVIDIA GPUs through CUDA: needs a build with the `cuda` feature and the NVIDIA driver.
    Cuda,
}

impl DeviceArg {
    /// The name `model::device_named` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Wgpu => "wgpu",
            Self::Cuda => "cuda",
        }
    }
}

/// `--device`, shared by every command that runs a network.
#[derive(Clone, Copy, Debug, Args)]
pub struct DeviceArgs {
    /// The backend: cpu (Burn's flex with slr's kernels), wgpu in a build with the `wgpu`
    /// feature, cuda in a build with the `cuda` feature.
    #[arg(long = "device", value_enum, default_value_t = DeviceArg::Cpu)]
    pub kind: DeviceArg,
}

/// Which simulation evolves the initial motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SimArg {
    /// No simulation: the densified hints (or the flow) as they are.
    None,
    /// 2D grid simulation on the image plane (PIC/FLIP, pressure projection).
    #[value(name = "2d")]
    Grid2d,
    /// 2.5D surface-only simulation on a mesh lifted with depth (the paper's SFS).
    Surface,
}

/// What the values of a depth file mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DepthKindArg {
    /// Larger values are farther.
    Depth,
    /// Larger values are nearer (inverse depth, as monocular depth networks output).
    Disparity,
}

/// How hints become motion: densification width, simulation and its parameters (shared by
/// `slr motion`, `slr animate` and `slr demo`).
#[derive(Debug, Args, Clone)]
pub struct SimArgs {
    /// Gaussian width of the hint weights, pixels of the photo [default: the hints file's
    /// sigma, else H / 5].
    #[arg(long)]
    pub sigma: Option<f32>,
    /// Simulation that evolves the initial motion.
    #[arg(long, value_enum, default_value_t = SimArg::Surface)]
    pub sim: SimArg,
    /// Depth of the fluid surface (PNG 8/16-bit or .npy) for --sim surface [default: a ground
    /// plane below a level camera].
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// What the values of --depth (and --obstacle-depth) mean.
    #[arg(long, value_enum, default_value_t = DepthKindArg::Depth)]
    pub depth_kind: DepthKindArg,
    /// Instead of --depth: estimate the surface's depth from the photo with this Depth
    /// Anything model folder (config.json + model.safetensors; see `slr depth`).
    #[arg(long, conflicts_with = "depth")]
    pub depth_model: Option<PathBuf>,
    /// The depth network's processor size (the side closer to it becomes a multiple of 14).
    #[arg(long, default_value_t = model::depth::DEFAULT_SIZE)]
    pub depth_size: usize,
    /// Obstacles (rocks, piers, inserted objects): a PNG mask, white where a solid boundary is.
    #[arg(long)]
    pub obstacles: Option<PathBuf>,
    /// Depth of the obstacles: parts behind the water surface are submerged and do not block.
    #[arg(long, requires = "obstacles")]
    pub obstacle_depth: Option<PathBuf>,
    /// Simulation steps (one frame each).
    #[arg(long, default_value_t = sim::SimOptions::default().steps)]
    pub steps: usize,
    /// Weak-incompressibility factor of the pressure projection, in (0, 1] (1 = full).
    #[arg(long, default_value_t = sim::SimOptions::default().incompressibility)]
    pub incompressibility: f32,
    /// PIC/FLIP blend of the particle update, in [0, 1] (1 = pure FLIP).
    #[arg(long, default_value_t = sim::SimOptions::default().flip)]
    pub flip: f32,
    /// Mesh vertex spacing of the surface simulation, pixels [default: max(3, ceil(max(W, H) / 256))].
    #[arg(long)]
    pub stride: Option<usize>,
    /// Keep the simulation's own speeds instead of rescaling its result to the initial
    /// motion's mean speed (the default keeps the hints' overall speed).
    #[arg(long)]
    pub keep_sim_speed: bool,
    /// Seed of the particle jitter.
    #[arg(long, default_value_t = sim::SimOptions::default().seed)]
    pub seed: u64,
}

/// A photo pixel `X,Y`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Point(pub i64, pub i64);

impl std::str::FromStr for Point {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (x, y) = s
            .split_once(',')
            .ok_or("expected X,Y in photo pixels, e.g. 120,340")?;
        Ok(Point(
            x.trim().parse().map_err(|_| format!("bad X in {s}"))?,
            y.trim().parse().map_err(|_| format!("bad Y in {s}"))?,
        ))
    }
}

/// Objects inserted into the photo (shared by `slr motion` and `slr animate`).
#[derive(Debug, Args, Clone, Default)]
pub struct InsertArgs {
    /// An object to insert: an image with transparency (RGBA PNG). Where its alpha is at least
    /// 0.5 it is a solid obstacle for the motion (as --obstacles), and `slr animate`
    /// composites it over every frame. Repeatable, each with its --at.
    #[arg(long = "insert", value_name = "OBJ.png")]
    pub objects: Vec<PathBuf>,
    /// Where an object's top-left corner goes, photo pixels `X,Y` (one per --insert, in
    /// order; it must lie in the photo, the object is clipped at the photo's edges).
    #[arg(long = "at", value_name = "X,Y", allow_hyphen_values = true)]
    pub at: Vec<Point>,
    /// Scale of the objects: one value for all, or one per --insert [default: 1].
    #[arg(long = "insert-scale", value_name = "S")]
    pub scale: Vec<f32>,
}

/// The motion translator options (shared by `slr motion`, `slr animate` and `slr edit`).
#[derive(Debug, Args, Clone)]
pub struct TranslatorArgs {
    /// Refine the hint-derived (or simulated) motion with the SPADE U-Net motion translator of
    /// this checkpoint (official motion .pth or ours), as the official hint pipeline does.
    #[arg(long)]
    pub motion_checkpoint: Option<PathBuf>,
    /// Working size of the motion translator (a multiple of 256) [default: --size, else 256].
    #[arg(long)]
    pub motion_size: Option<usize>,
    /// Feed the translator the dense hint in pixels per frame of the photo, unscaled, as the
    /// official test script does (its training scales hints to the working size, which is the
    /// default here).
    #[arg(long, requires = "motion_checkpoint")]
    pub official_hint_scale: bool,
}

/// Where the LPIPS AlexNet weights come from (shared by `slr metrics` and `slr eval`).
#[derive(Debug, Args)]
pub struct LpipsArgs {
    /// LPIPS AlexNet weights (.safetensors) [default: $SLR_LPIPS_WEIGHTS, else
    /// weights/lpips_alex_v0.1.safetensors in the shared folder (../shared or $SLR_SHARED)].
    #[arg(long)]
    pub lpips_weights: Option<PathBuf>,
    /// Instead of --lpips-weights: torchvision's AlexNet .pth (with --lpips-heads).
    #[arg(long, requires = "lpips_heads", conflicts_with = "lpips_weights")]
    pub alexnet: Option<PathBuf>,
    /// The LPIPS v0.1 heads, lpips/weights/v0.1/alex.pth (with --alexnet).
    #[arg(long, requires = "alexnet")]
    pub lpips_heads: Option<PathBuf>,
}

/// Dataset layouts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DatasetArg {
    /// Holynski's eulerian_data (train/, validation/, avr_image/, ...).
    Holynski,
    /// The CLAW test set (test/<scene>{_input.jpg,.flo,.mp4}).
    Claw,
    /// Folders <clip>/frames/*.png + <clip>/flow.npy.
    Folder,
}

/// A shard `i/n` (1-based i).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard(pub usize, pub usize);

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (i, n) = s.split_once('/').ok_or("expected i/n, e.g. 2/8")?;
        let (i, n): (usize, usize) = (
            i.trim().parse().map_err(|_| "bad i")?,
            n.trim().parse().map_err(|_| "bad n")?,
        );
        if n == 0 || i == 0 || i > n {
            return Err(format!("shard {i}/{n}: i must be in 1..=n"));
        }
        Ok(Shard(i, n))
    }
}
