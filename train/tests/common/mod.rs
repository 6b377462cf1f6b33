//! Helpers shared by the training tests.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use data::{DatasetKind, PrepareOptions, SynthOptions};
use train::{TrainConfig, TrainOptions};

/// Synthetic clips of `photo` in `root` (folder layout) with their averaged backgrounds.
pub fn synth_clips(photo: &image::RgbImage, root: &Path, opts: &SynthOptions) -> PathBuf {
    data::synthesize(photo, root, opts).unwrap();
    data::prepare(
        DatasetKind::Folder,
        root,
        &PrepareOptions::default(),
        |_, _, _, _| {},
    )
    .unwrap();
    root.to_path_buf()
}

/// A fresh CPU (flex + autodiff) run of `cfg` on the folder dataset in `root`, written to `out`,
/// without a progress bar.
pub fn options(cfg: TrainConfig, root: &Path, out: &Path) -> TrainOptions {
    TrainOptions {
        config: cfg,
        dataset: DatasetKind::Folder,
        root: root.to_path_buf(),
        init: Vec::new(),
        resume: false,
        max_iters: None,
        out: out.to_path_buf(),
        perceptual_weights: None,
        device: Device::flex().autodiff(),
        replicas: Vec::new(),
        progress: false,
    }
}
