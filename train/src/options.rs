//! What a run is given ([`TrainOptions`]) and what it gives back ([`Summary`]).

use std::path::PathBuf;

use burn::prelude::*;
use data::DatasetKind;

use crate::TrainConfig;

/// What a run is given besides its config.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// The config.
    pub config: TrainConfig,
    /// Dataset layout.
    pub dataset: DatasetKind,
    /// Dataset root.
    pub root: PathBuf,
    /// Where `slr prepare` wrote its index and backgrounds (its `--out`). `None`: the dataset
    /// root, when it holds an `index.json`.
    pub prepared: Option<PathBuf>,
    /// Checkpoints to start from (merged; keys they lack are initialised freshly).
    pub init: Vec<PathBuf>,
    /// Continue the run in `out` from its latest checkpoint.
    pub resume: bool,
    /// Start afresh in `out` even when it holds a run (which is removed first). Without it
    /// (and without `resume`) a non-empty `out` is refused: a new run never mixes its logs
    /// and checkpoints with an old one's.
    pub overwrite: bool,
    /// Stop at this iteration (counted from the start of the run, resumed ones included).
    pub max_iters: Option<usize>,
    /// The run directory.
    pub out: PathBuf,
    /// Weights of the perceptual network (VGG19: an official checkpoint or a torchvision
    /// `vgg19` state dict; AlexNet: the LPIPS weights). Default for AlexNet:
    /// `../shared/weights/lpips_alex_v0.1.safetensors`.
    pub perceptual_weights: Option<PathBuf>,
    /// The training device (autodiff).
    pub device: Device,
    /// Data-parallel training: further autodiff devices (they may repeat `device`). Every batch
    /// is split into `1 + replicas.len()` equal shards, one per device; the gradients are summed
    /// on `device` (each shard's loss divided by the number of shards) and one optimiser step
    /// is taken there; the replicas then get its weights and buffers, as PyTorch's DDP
    /// broadcasts them. Empty: one device.
    pub replicas: Vec<Device>,
    /// Show progress on stderr: a bar on a terminal, else a plain line every `log_every`
    /// iterations; validation results either way.
    pub progress: bool,
    /// Iterations between the plain progress lines (off a terminal).
    pub log_every: usize,
}

/// How a run ended.
#[derive(Clone, Debug)]
pub struct Summary {
    /// Iterations done (in total).
    pub iterations: usize,
    /// The last checkpoint folder.
    pub checkpoint: PathBuf,
    /// The validation loss (eval-mode L1 of the prediction; end-point error for the motion
    /// stage) before the first iteration of this invocation and at the end.
    pub validation: (f64, f64),
    /// The best validation loss of the run (that of `checkpoints/best`).
    pub best_validation: f64,
}
