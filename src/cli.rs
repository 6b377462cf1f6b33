//! Command-line options (clap). Only parsing lives here; `commands` converts these into the
//! library crates' plain option structs.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// slr animates the water in a still photograph (SLR-SFS, ICCV 2023), in pure Rust.
#[derive(Debug, Parser)]
#[command(name = "slr", version, about, long_about = None)]
pub struct Opts {
    /// More log output on stderr (-v info, -vv debug, -vvv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,

    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
// Parsed once per run: the size difference between variants does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Turn a fluid mask and motion hints (or a flow file) into a dense motion field, optionally
    /// evolved by a 2D or a 2.5D surface-only fluid simulation, and write it as .flo or .npy.
    Motion(MotionArgs),
    /// Compare two images with the paper's metrics: LPIPS (AlexNet v0.1, both the standard [-1, 1]
    /// convention and the SLR-SFS [0, 1] one), PSNR and SSIM as the official evaluation computes them.
    Metrics(MetricsArgs),
    /// Animate a photo into a seamless loop: with an SLR checkpoint, or with the weight-free
    /// pixel renderer; motion from a flow file or from a mask and hints (optionally simulated
    /// and refined by the motion translator). Writes mp4, GIF, PNG frames or npy.
    Animate(AnimateArgs),
    /// Animate the bundled example (Chenonceau): surface simulation of its hints, pixel renderer
    /// (or --checkpoint); writes demo.gif and demo.mp4.
    Demo(DemoArgs),
    /// Validate a dataset (Holynski, CLAW or folders), compute the missing averaged
    /// backgrounds (avr_image/<id>.png) and write an index; bad clips are reported and skipped
    /// (exit code 3 when any failed; 1 on an error that stops the run; 2 is a usage error).
    Prepare(PrepareArgs),
    /// Write synthetic clips with ground truth (background, fluid layer, alpha, flow) in the
    /// folder layout, for tests and training smoke runs.
    Synth(SynthArgs),
    /// Evaluate as the paper does (LPIPS, PSNR, SSIM; all and fluid region): a predicted
    /// sequence against its video, or a checkpoint on a dataset (CLAW, Holynski validation);
    /// `slr eval merge` joins shards. Exit code 3 when some scenes could not be evaluated
    /// (each is listed in the report's "failed").
    Eval(EvalArgs),
    /// Convert a checkpoint (official .pth, ours, or a training checkpoint) into a clean
    /// inference checkpoint (safetensors or Burn burnpack) that slr animate loads.
    Export(ExportArgs),
    /// Print what a checkpoint holds: architecture, working size, parts, parameter counts.
    Info(InfoArgs),
    /// Train the SLR networks: stage fluid (1), background (2) or joint (3), the motion
    /// translator (motion) and the fluid fine-tune on predicted motion (finetune), from a TOML config
    /// (configs/), on a Holynski, CLAW or folder dataset; checkpoints, --resume, validation,
    /// JSONL logs and PNG plots go to the run directory.
    Train(TrainArgs),
    /// Open the interactive editor in the browser: paint the water, drag motion hints, drop
    /// obstacles, preview the motion and the loop, export everything (local web server).
    Edit(EditArgs),
    /// Print a shell completion script (e.g. `slr completions bash > ~/.local/share/bash-completion/completions/slr`).
    Completions(CompletionsArgs),
    /// Estimate a photo's relative inverse depth (larger = nearer) with Depth Anything (V1/V2,
    /// a transformers model folder: config.json + model.safetensors); for --sim surface.
    Depth(DepthArgs),
    /// Estimate the forward optical flow between two frames with RAFT (torchvision's
    /// raft_large .pth), in pixels: u (right), v (down).
    Flow(FlowArgs),
    /// Time what a long run costs on this machine: per-video encode and per-frame render at W
    /// (256 and the paper's 768 unless --size), one stage-3 training step with the official loss
    /// stack, the motion translator, LPIPS and SSIM of a 384x512 pair; with peak memory.
    Bench(BenchArgs),
}

/// The figures of `slr bench`, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BenchFigure {
    /// The SLR per-video part (encoder, Z, background, alpha encoder) at each W.
    Encode,
    /// The SLR per-frame part (two splats, fluid decoder, alpha refiner, composite) at each W.
    Render,
    /// The motion translator's forward at each W (rounded up to a multiple of 256).
    Motion,
    /// LPIPS (AlexNet v0.1) of one 384x512 pair.
    Lpips,
    /// SSIM (the official 11x11 Gaussian) of one 384x512 pair.
    Ssim,
    /// One stage-3 training iteration with the official loss stack (configs/joint.toml).
    Train,
    /// Depth Anything V2 Small (random weights) on a 518x518 input.
    Depth,
    /// RAFT (raft_large, random weights) on a 256x448 pair with 12 flow updates.
    Flow,
}

/// Options of `slr bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// The working size W of encode, render and the motion translator [default: 256 and the
    /// paper's evaluation size 768].
    #[arg(long)]
    pub size: Option<usize>,
    /// The training step's batch [default: 16 (the official stage-3 batch) on a GPU, 1 on the CPU].
    #[arg(long)]
    pub batch: Option<usize>,
    /// The training step's W (the official stage-3 size).
    #[arg(long, default_value_t = 256)]
    pub train_size: usize,
    /// Timed runs of each figure (after one untimed warm-up); the median is reported.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Only these figures (comma-separated) [default: all].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub only: Vec<BenchFigure>,
    /// VGG19 weights of the training step's perceptual loss [default: random weights: the
    /// official cost, timing only].
    #[arg(long)]
    pub perceptual: Option<PathBuf>,
    #[command(flatten)]
    pub lpips: LpipsArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Devices of the training step (data parallel, as `slr train --devices`).
    #[arg(long, default_value_t = 1)]
    pub devices: usize,
    /// One JSON object instead of one line per figure.
    #[arg(long)]
    pub json: bool,
}

/// Options of `slr completions`.
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

/// Options of `slr metrics`.
#[derive(Debug, Args)]
pub struct MetricsArgs {
    /// The predicted image (PNG or JPEG).
    #[arg(long)]
    pub pred: PathBuf,
    /// The ground-truth image, same size.
    #[arg(long)]
    pub gt: PathBuf,
    /// Print one JSON object {"lpips", "lpips_slr", "psnr", "ssim"} instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub lpips: LpipsArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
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

/// The motion translator options (shared by `slr motion` and `slr animate`).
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

/// Options of `slr motion`.
#[derive(Debug, Args)]
pub struct MotionArgs {
    /// The photo (PNG or JPEG).
    #[arg(long)]
    pub image: PathBuf,
    /// Fluid mask: a PNG of the photo's size, white (>= 128) where the fluid is.
    #[arg(long)]
    pub mask: PathBuf,
    /// Motion hints JSON: {"hints": [{"x", "y", "u", "v"}], "sigma"}, positions in pixels of
    /// the photo, velocities in pixels per frame.
    #[arg(long, conflicts_with = "flow", required_unless_present = "flow")]
    pub hints: Option<PathBuf>,
    /// A dense flow instead of hints (.flo, .npy or Holynski _motion.pth; pixels per frame, the
    /// photo's size).
    #[arg(long)]
    pub flow: Option<PathBuf>,
    #[command(flatten)]
    pub sim: SimArgs,
    #[command(flatten)]
    pub translator: TranslatorArgs,
    #[command(flatten)]
    pub insert: InsertArgs,
    /// Work and write at SIZE x SIZE (as the networks do) instead of the photo's resolution;
    /// the motion is scaled per axis, in pixels per frame at that size.
    #[arg(long)]
    pub size: Option<usize>,
    /// Output motion: .flo or .npy ([1, 2, H, W] float32).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a picture of the motion (colour wheel and arrows over the photo) as PNG.
    #[arg(long)]
    pub viz: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Which renderer draws the frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RendererArg {
    /// The network of --checkpoint.
    Network,
    /// The weight-free pixel renderer (Eulerian splatting of the photo's pixels).
    Pixel,
}

/// Output formats of `slr animate`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// H.264 mp4 (yuv420p) through ffmpeg.
    Mp4,
    /// Animated GIF, looping.
    Gif,
    /// A folder of PNG frames (000000.png, ...).
    Png,
    /// float32 [N, 3, H, W] in [0, 1], unquantised.
    Npy,
}

/// Options of `slr animate`.
#[derive(Debug, Args)]
pub struct AnimateArgs {
    /// The photo (PNG or JPEG), or a float32 .npy [3, H, W] in [0, 1].
    #[arg(long)]
    pub image: PathBuf,
    /// The motion: .flo, .npy or Holynski _motion.pth, pixels per frame, at the photo's size
    /// (or at SIZE x SIZE).
    #[arg(long, conflicts_with = "hints", required_unless_present = "hints")]
    pub flow: Option<PathBuf>,
    /// Fluid mask (PNG, white = fluid): needed with --hints; with --flow it limits the pixel
    /// renderer's motion [default there: where the flow is faster than a tenth of its mean].
    #[arg(long, required_unless_present = "flow")]
    pub mask: Option<PathBuf>,
    /// Motion hints JSON (see `slr motion`).
    #[arg(long)]
    pub hints: Option<PathBuf>,
    #[command(flatten)]
    pub sim: SimArgs,
    #[command(flatten)]
    pub translator: TranslatorArgs,
    #[command(flatten)]
    pub insert: InsertArgs,
    /// Replace the background layer with this image or video (frame t mod its length):
    /// `(1 - M) background + M new` (M = --background-mix), resized to W as the photo is. Needs
    /// a two-layer checkpoint (SLR v1).
    #[arg(long, value_name = "IMG|VIDEO")]
    pub replace_background: Option<PathBuf>,
    /// M of --replace-background, in [0, 1] (the paper's layer-replacement figure: 0.75).
    #[arg(
        long,
        value_name = "M",
        default_value_t = infer::DEFAULT_BACKGROUND_MIX,
        requires = "replace_background"
    )]
    pub background_mix: f32,
    /// Replace the fluid layer of every frame with this image or looping video:
    /// `(1 - M) fluid_t + M new_t` (M = --fluid-mix), composited with the network's alphas.
    #[arg(long, value_name = "IMG|VIDEO")]
    pub replace_fluid: Option<PathBuf>,
    /// M of --replace-fluid, in [0, 1] (the paper's figure: 0.5).
    #[arg(
        long,
        value_name = "M",
        default_value_t = infer::DEFAULT_FLUID_MIX,
        requires = "replace_fluid"
    )]
    pub fluid_mix: f32,
    /// SLR checkpoint (SLR v1 or the single-layer baseline): a file (official .pth,
    /// .safetensors, .bpk), a checkpoint folder (RUN/checkpoints/best, .../latest,
    /// .../iter-K) or a run directory (its best checkpoint).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Renderer [default: network with --checkpoint, else pixel].
    #[arg(long, value_enum)]
    pub renderer: Option<RendererArg>,
    /// Working size W (square) [default: the checkpoint's stored W, else 256, for networks (as
    /// slr eval); the photo's own size for the pixel renderer]. Frames are resized back to the
    /// photo's size.
    #[arg(long)]
    pub size: Option<usize>,
    /// Frames per loop N (frame N equals frame 0).
    #[arg(long, default_value_t = infer::AnimateOptions::default().frames)]
    pub frames: usize,
    /// Frames per second of mp4 and GIF output (at most 240).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Multiplies the motion (negative values reverse it: `--speed -1`).
    #[arg(long, default_value_t = infer::AnimateOptions::default().speed, allow_negative_numbers = true)]
    pub speed: f32,
    /// Also write the background, fluid layer and composite alpha sequences next to --out
    /// (<name>_background, <name>_fluid, <name>_alpha).
    #[arg(long)]
    pub layers: bool,
    /// Output format [default: from the extension of --out: .mp4, .gif, .npy, else a PNG folder].
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// Output file: .mp4, .gif or .npy, or a folder of PNG frames (no extension, or with
    /// --format png).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Options of `slr demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Animate with this SLR checkpoint instead of the pixel renderer (a file, a checkpoint
    /// folder or a run directory).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Folder for demo.gif and demo.mp4.
    #[arg(long, visible_alias = "out-dir", default_value = ".")]
    pub out: PathBuf,
    /// Frames per loop.
    #[arg(long, default_value_t = infer::AnimateOptions::default().frames)]
    pub frames: usize,
    /// Working size [default: the photo's size, 1024x768, for the pixel renderer; the
    /// checkpoint's stored W, else 256, for a network].
    #[arg(long)]
    pub size: Option<usize>,
    #[command(flatten)]
    pub device: DeviceArgs,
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

/// Options of `slr prepare`.
#[derive(Debug, Args)]
pub struct PrepareArgs {
    /// The dataset layout; `videos`: a folder of videos that become a `folder` dataset at
    /// --out (frames + flow.npy from RAFT, see --flow-model).
    #[arg(long, value_enum)]
    pub dataset: PrepareDatasetArg,
    /// The dataset root (for `videos`: the folder of video files).
    #[arg(long)]
    pub root: PathBuf,
    /// Where avr_image/ and the index go [default: the root]; for `videos` (required): the
    /// new dataset's folder.
    #[arg(long, required_if_eq("dataset", "videos"))]
    pub out: Option<PathBuf>,
    /// Process every n-th clip only (i/n, 1-based), for cluster schedulers; the index is then
    /// index-<i>-of-<n>.json.
    #[arg(long)]
    pub shard: Option<Shard>,
    /// `videos`: torchvision's raft_large weights (.pth) that estimate each video's flow.
    #[arg(long, required_if_eq("dataset", "videos"))]
    pub flow_model: Option<PathBuf>,
    /// `videos`: resize the frames so the shorter side is SIZE pixels (aspect kept) [default:
    /// the video's size; RAFT's memory grows with the square of the pixel count].
    #[arg(long)]
    pub size: Option<usize>,
    /// `videos`: the frame pairs whose forward flows are averaged into flow.npy (the paper's
    /// window).
    #[arg(long, default_value_t = infer::DEFAULT_FLOW_WINDOW)]
    pub flow_window: usize,
    /// `videos`: RAFT's flow updates.
    #[arg(long, default_value_t = model::flow::DEFAULT_ITERS)]
    pub iters: usize,
    /// `videos`: write only the first N frames of each video [default: all].
    #[arg(long)]
    pub max_frames: Option<usize>,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// What `slr prepare` reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PrepareDatasetArg {
    /// Holynski's eulerian_data.
    Holynski,
    /// CLAW.
    Claw,
    /// Plain folders of frames with a flow.npy.
    Folder,
    /// A folder of videos (any format ffmpeg reads), made into a `folder` dataset.
    Videos,
}

/// Options of `slr synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output folder (one sub-folder per clip).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of clips.
    #[arg(long, default_value_t = data::SynthOptions::default().clips)]
    pub clips: usize,
    /// Frame size W (square).
    #[arg(long, default_value_t = data::SynthOptions::default().size)]
    pub size: usize,
    /// Frames per clip.
    #[arg(long, default_value_t = data::SynthOptions::default().frames)]
    pub frames: usize,
    /// Seed.
    #[arg(long, default_value_t = data::SynthOptions::default().seed)]
    pub seed: u64,
    /// Background photo [default: the bundled example].
    #[arg(long)]
    pub background: Option<PathBuf>,
}

/// Datasets `slr eval` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum EvalDatasetArg {
    /// The CLAW test set.
    Claw,
    /// Holynski's validation clips (ids >= 00980).
    #[value(name = "holynski-val")]
    HolynskiVal,
}

/// Options of `slr eval`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub merge: Option<EvalCommand>,
    #[command(flatten)]
    pub device: DeviceArgs,

    /// Predicted frames: a folder of PNGs (000000.png, ...).
    #[arg(long, conflicts_with_all = ["checkpoint", "dataset"], requires_all = ["gt", "flow"])]
    pub pred: Option<PathBuf>,
    /// Ground truth of --pred: a video or a folder of frames.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Ground-truth motion of --pred (.flo, .npy, _motion.pth): defines the fluid region.
    #[arg(long)]
    pub flow: Option<PathBuf>,
    /// The input still of --pred (fluid region: the prediction outside it is replaced by it)
    /// [default: the first ground-truth frame].
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Checkpoint to evaluate on --dataset: a file, a checkpoint folder or a run directory
    /// (its best checkpoint).
    #[arg(long, requires_all = ["dataset", "root"])]
    pub checkpoint: Option<PathBuf>,
    /// Dataset of --checkpoint.
    #[arg(long, value_enum)]
    pub dataset: Option<EvalDatasetArg>,
    /// Dataset root.
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Working size W of the network [default: the checkpoint's stored W, else 256, as slr
    /// animate; the paper uses 768].
    #[arg(long)]
    pub size: Option<usize>,
    /// Frames per video.
    #[arg(long, default_value_t = infer::AnimateOptions::default().frames)]
    pub frames: usize,
    /// Align file: the flow is multiplied by align[scene] / frames (official _align runs).
    #[arg(long)]
    pub align: Option<PathBuf>,
    /// Evaluate every n-th scene only (i/n, 1-based); merge the shards with `slr eval merge`.
    #[arg(long)]
    pub shard: Option<Shard>,
    #[command(flatten)]
    pub lpips: LpipsArgs,
    /// Output JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Subcommands of `slr eval`.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Merge shard results into one (overall means recomputed over all frames).
    Merge {
        /// Shard JSON files.
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Output JSON.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// Burn's burnpack (.bpk).
    Burnpack,
    /// safetensors.
    Safetensors,
}

/// Which part to export.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ExportPart {
    /// Every network in the checkpoint (generator, motion translator, discriminator, VGG).
    All,
    /// The image generator only (SLR v1 or single layer).
    Generator,
    /// The motion translator only.
    Motion,
}

/// Options of `slr export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The checkpoint to convert: a file, a checkpoint folder or a run directory (its best
    /// checkpoint).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    pub to: ExportFormat,
    /// Output file (.bpk or .safetensors).
    #[arg(long)]
    pub out: PathBuf,
    /// Which networks to keep (optimiser state is always dropped).
    #[arg(long, value_enum, default_value_t = ExportPart::All)]
    pub part: ExportPart,
}

/// Options of `slr info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The checkpoint: a file, a checkpoint folder or a run directory (its best checkpoint).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Options of `slr depth`.
#[derive(Debug, Args)]
pub struct DepthArgs {
    /// The photo (PNG or JPEG).
    #[arg(long)]
    pub image: PathBuf,
    /// The Depth Anything model folder: config.json + model.safetensors, as released
    /// (e.g. Depth-Anything-V2-Small-hf; Small, Base and Large load).
    #[arg(long)]
    pub depth_model: PathBuf,
    /// The processor's target size: the photo is resized (aspect kept, scaling as little as
    /// possible) so each side is a multiple of 14 near it.
    #[arg(long, default_value_t = model::depth::DEFAULT_SIZE)]
    pub size: usize,
    /// Output: .npy (float32 [H, W] at the photo's size, as predicted) or .png (16-bit,
    /// normalised: nearest white). Both are relative inverse depth: read them with
    /// --depth-kind disparity.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a coloured picture of the depth (PNG; yellow near, dark far).
    #[arg(long)]
    pub viz: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Options of `slr flow`.
#[derive(Debug, Args)]
pub struct FlowArgs {
    /// The two frames A B (PNG or JPEG, the same size): the flow goes from A to B.
    #[arg(long, num_args = 2, value_names = ["A", "B"], required = true)]
    pub frames: Vec<PathBuf>,
    /// torchvision's raft_large weights (.pth state dict, e.g. raft_large_C_T_SKHT_V2-ff5fadd5.pth).
    #[arg(long)]
    pub flow_model: PathBuf,
    /// Flow updates (RAFT's recurrent iterations; torchvision's default).
    #[arg(long, default_value_t = model::flow::DEFAULT_ITERS)]
    pub iters: usize,
    /// Output: .flo or .npy ([1, 2, H, W] float32), pixels, u then v.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a picture of the flow (colour wheel and arrows over frame A) as PNG.
    #[arg(long)]
    pub viz: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Options of `slr edit`.
#[derive(Debug, Args)]
pub struct EditArgs {
    /// The photo (PNG or JPEG).
    #[arg(long)]
    pub image: PathBuf,
    /// Where exports go.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Port (0: any free port).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Address to bind (the default serves this machine only).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: std::net::IpAddr,
    /// An SLR checkpoint for previews and exports (else the pixel renderer): a file, a
    /// checkpoint folder, or a run directory (its best checkpoint).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Estimate the water surface's depth for the surface simulation with this Depth Anything
    /// model folder (config.json + model.safetensors), once, at start.
    #[arg(long)]
    pub depth_model: Option<PathBuf>,
    /// The depth network's processor size.
    #[arg(long, default_value_t = model::depth::DEFAULT_SIZE)]
    pub depth_size: usize,
    /// Open the editor in the default browser once it listens.
    #[arg(long)]
    pub open: bool,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// The stage `slr train` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum StageArg {
    /// Stage 1: encoder + Z + partial-convolution decoder (the single-layer network).
    Fluid,
    /// Stage 2: the background network against the averaged frames.
    Background,
    /// Stage 3: everything jointly with the alpha encoder and refiner.
    Joint,
    /// The SPADE U-Net motion translator (EPE + GAN on flows, online hints).
    Motion,
    /// The fluid branch fine-tuned on a frozen motion translator's predicted motion (--init
    /// takes the stage-1 and the motion checkpoints).
    Finetune,
}

/// Options of `slr train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The stage (overrides the config's `stage`).
    #[arg(long, value_enum, required_unless_present = "resume")]
    pub stage: Option<StageArg>,
    /// The TOML config (see configs/: official values, and cpu-*.toml presets).
    #[arg(long, required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// The dataset layout [default: the config's [inputs] dataset].
    #[arg(long, value_enum)]
    pub dataset: Option<DatasetArg>,
    /// The dataset root [default: the config's [inputs] root].
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Where `slr prepare --out DIR` wrote its index.json and averaged backgrounds (the
    /// background and joint stages need them) [default: the dataset root, when it holds an
    /// index.json]. Clips the index marks as failed are left out, with one warning; clips it
    /// does not list are checked (headers, frame counts) before the first iteration.
    #[arg(long)]
    pub prepared: Option<PathBuf>,
    /// Checkpoints to start from (official .pth or ours; several are merged, e.g. a stage-1
    /// and a stage-2 checkpoint for stage 3; what they lack is initialised freshly).
    #[arg(long, num_args = 1..)]
    pub init: Vec<PathBuf>,
    /// Continue run RUN from its latest checkpoint: its config.toml says the stage, config,
    /// dataset and root, so nothing must be retyped (flags given again must agree with it).
    /// `--resume` alone continues the run in --out.
    #[arg(long, value_name = "RUN", num_args = 0..=1, conflicts_with = "overwrite")]
    pub resume: Option<Option<PathBuf>>,
    /// Replace the run in --out (by default a non-empty --out is refused, so that a new run
    /// never mixes with an old one).
    #[arg(long, requires = "out")]
    pub overwrite: bool,
    /// Stop at this iteration, counted from the start of the run (resumed iterations included).
    #[arg(long)]
    pub max_iters: Option<usize>,
    /// The run directory [default: runs/<stage>-<UTC date>-<time>, a new one per run].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Weights of the perceptual network (VGG19 .pth or official checkpoint; LPIPS AlexNet
    /// safetensors when perceptual_net = "alex"), or `random`: VGG19 with random weights, the
    /// official loss's cost without its meaning (timing and smoke runs only).
    #[arg(long)]
    pub perceptual: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Number of devices for data-parallel training: every batch is split into equal shards,
    /// one per device (the batch must divide evenly), and the gradients are summed on the
    /// first. With `--device cuda` the first N CUDA GPUs, whose gradients Burn all-reduces
    /// (NCCL); with `--device wgpu` the first N discrete GPUs; with `cpu` N shards on the CPU.
    #[arg(long, default_value_t = 1)]
    pub devices: usize,
    /// Print a plain progress line every this many iterations when stderr is not a terminal
    /// (nohup, Slurm, `| tee`); on a terminal a progress bar shows instead.
    #[arg(long, default_value_t = 10)]
    pub log_every: usize,
}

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
