//! Options of the dataset commands: `slr prepare`, `slr synth` and `slr eval`.

use std::path::PathBuf;

use clap::{Args, Subcommand, ValueEnum};

use super::*;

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
