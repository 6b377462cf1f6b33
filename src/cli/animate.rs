//! Options of the commands that make motion and frames from a photo: `slr motion`, `slr
//! animate`, `slr demo`, `slr depth`, `slr flow` and `slr edit`.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::*;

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
    #[arg(long, default_value_t = infer::DEFAULT_FPS)]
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
    /// The motion translator refining the motion of every view, preview and export.
    #[command(flatten)]
    pub translator: TranslatorArgs,
    /// Open the editor in the default browser once it listens.
    #[arg(long)]
    pub open: bool,
    #[command(flatten)]
    pub device: DeviceArgs,
}
