//! Helpers shared by the training tests (each test binary uses some of them).
#![allow(dead_code)]

use std::collections::BTreeMap;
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
        prepared: None,
        init: Vec::new(),
        resume: false,
        overwrite: false,
        max_iters: None,
        out: out.to_path_buf(),
        perceptual_weights: None,
        device: Device::flex().autodiff(),
        replicas: Vec::new(),
        progress: false,
        log_every: 10,
    }
}

/// Three synthetic clips at 32 x 32 in `dir/clips` with their averaged backgrounds.
pub fn small_clips(dir: &Path) -> PathBuf {
    let photo = image::RgbImage::from_fn(96, 64, |x, y| {
        image::Rgb([(x * 2) as u8, (y * 3) as u8, ((x + y) % 256) as u8])
    });
    synth_clips(
        &photo,
        &dir.join("clips"),
        &SynthOptions {
            clips: 3,
            size: 32,
            frames: 12,
            seed: 1,
            shallow_alpha: 0.3,
        },
    )
}

/// The generator tensors of a run's latest checkpoint.
pub fn latest_generator(run: &Path) -> BTreeMap<String, model::RawTensor> {
    let dir = train::run_dir::latest(run).unwrap();
    model::Checkpoint::open(&dir.join("generator.safetensors"))
        .unwrap()
        .tensors()
        .clone()
}

/// Runs `opts(out)` to iteration `stop`, then resumes it to its end (`end` iterations).
pub fn train_interrupted(
    opts: impl Fn(&Path) -> TrainOptions,
    out: &Path,
    stop: usize,
    end: usize,
) {
    let mut first = opts(out);
    first.max_iters = Some(stop);
    assert_eq!(train::train(&first).unwrap().iterations, stop);
    let mut rest = opts(out);
    rest.resume = true;
    assert_eq!(train::train(&rest).unwrap().iterations, end);
}

/// Asserts that two runs' latest generators are equal bit for bit.
pub fn assert_same_generator(a: &Path, b: &Path) {
    let (a_t, b_t) = (latest_generator(a), latest_generator(b));
    assert_eq!(a_t.len(), b_t.len());
    for (k, t) in &a_t {
        assert_eq!(
            &b_t[k].data,
            &t.data,
            "{k}: {} and {} differ",
            a.display(),
            b.display()
        );
    }
}
