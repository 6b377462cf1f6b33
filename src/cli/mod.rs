//! Command-line options (clap). Only parsing lives here; `commands` converts these into the
//! library crates' plain option structs.

mod animate;
mod datasets;
mod shared;
mod tools;

use clap::{Parser, Subcommand};

pub use animate::*;
pub use datasets::*;
pub use shared::*;
pub use tools::*;

/// slr animates the water in a still photograph (SLR-SFS, ICCV 2023), in Rust.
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
