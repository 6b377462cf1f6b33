//! Options of `slr train`, `slr export`, `slr info`, `slr metrics`, `slr bench` and `slr
//! completions`.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::*;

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
    #[arg(long, default_value_t = train::TrainConfig::default().size)]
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
