//! Timing training iterations on synthetic clips: what `slr bench` and `cargo bench -p train
//! --bench step` report.

use std::path::PathBuf;

use burn::prelude::*;
use data::{DatasetKind, PrepareOptions, SynthOptions};

use crate::{Error, Result, TrainConfig, TrainOptions};

/// What [`time_steps`] measures.
#[derive(Clone, Debug)]
pub struct StepBench {
    /// The stage, size, batch and loss terms to time (its schedule, validation and checkpoint
    /// settings are replaced: one long epoch, one validation batch before the first iteration,
    /// no checkpoint or standing pass inside the timed iterations).
    pub config: TrainConfig,
    /// The perceptual network's weights (a file, or [`crate::RANDOM_PERCEPTUAL`]).
    pub perceptual_weights: Option<PathBuf>,
    /// The autodiff device, and the further ones of a data-parallel step.
    pub devices: Vec<Device>,
    /// Timed iterations (one more runs first and is not counted: its one-off allocations and
    /// kernel compilations are not a step's cost).
    pub iterations: usize,
}

/// Seconds of each timed iteration (as the run's `log.jsonl` records them), from a run on two
/// synthetic clips at the config's size in a temporary folder, which is removed afterwards.
pub fn time_steps(bench: &StepBench) -> Result<Vec<f64>> {
    let size = bench.config.size;
    let dir = tempfile::tempdir().map_err(|e| Error::file(&std::env::temp_dir(), e))?;
    let root = dir.path().join("clips");
    // A photo with texture at every scale, 3:2 as the datasets' frames.
    let photo = image::RgbImage::from_fn(3 * size as u32 / 2, size as u32, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, ((x * y) % 256) as u8])
    });
    data::synthesize(
        &photo,
        &root,
        &SynthOptions {
            clips: 2,
            size,
            frames: 12,
            seed: 0,
            shallow_alpha: 0.3,
        },
    )?;
    data::prepare(
        DatasetKind::Folder,
        &root,
        &PrepareOptions::default(),
        |_, _, _, _| {},
    )?;
    let config = TrainConfig {
        epoch_iters: 1_000_000,
        max_epochs: 1,
        checkpoint_every: 1_000_000,
        holdout: 1,
        validation_batches: 1,
        standing_stats: 0,
        inputs: None,
        ..bench.config.clone()
    };
    let (device, replicas) = bench
        .devices
        .split_first()
        .ok_or_else(|| Error::Usage("a step benchmark needs a device".into()))?;
    let out = dir.path().join("run");
    let opts = TrainOptions {
        config,
        dataset: DatasetKind::Folder,
        root,
        prepared: None,
        init: Vec::new(),
        resume: false,
        overwrite: false,
        max_iters: Some(bench.iterations + 1),
        out: out.clone(),
        perceptual_weights: bench.perceptual_weights.clone(),
        device: device.clone(),
        replicas: replicas.to_vec(),
        progress: false,
        log_every: usize::MAX,
    };
    crate::train(&opts)?;
    let log_path = out.join("log.jsonl");
    let log = std::fs::read_to_string(&log_path).map_err(|e| Error::file(&log_path, e))?;
    Ok(log
        .lines()
        .skip(1)
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["seconds"].as_f64())
        .collect())
}
