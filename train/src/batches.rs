//! The batches a run draws: the training loader's options, and the fixed batches drawn once
//! and reused (the validation items, and the standing pass's training items).

use burn::prelude::*;
use data::{Dataset, SampleOptions};

use crate::loader::{Batch, ClipCache, LoaderOptions, collate, make_item};

use crate::{Result, TrainConfig};

/// The training loader's options for `cfg`, from its first batch to the end of its epochs.
pub(crate) fn loader_options(cfg: &TrainConfig) -> LoaderOptions {
    LoaderOptions {
        batch: cfg.batch,
        workers: cfg.workers,
        prefetch: 2,
        seed: cfg.seed,
        epoch: 0,
        batches: None,
        first_batch: 0,
        balanced: cfg.balanced,
        sample: SampleOptions {
            size: cfg.size,
            augment: true,
            hints: cfg.stage.needs_hints(),
        },
        cache_bytes: 1 << 30,
    }
}

/// Batches drawn once and reused: the validation items (unaugmented, from the held-out clips)
/// or the standing pass's training items (augmented as in training).
pub(crate) struct FixedBatches {
    pub batches: Vec<Batch>,
}

impl FixedBatches {
    /// `validation_batches` (at least one) unaugmented batches of `set`.
    pub fn validation(set: &Dataset, cfg: &TrainConfig, device: &Device) -> Result<Self> {
        Self::items(
            set,
            cfg,
            cfg.validation_batches.max(1),
            false,
            0x5eed,
            device,
        )
    }

    /// The standing pass's training items (augmented as in training, fixed).
    pub fn standing(set: &Dataset, cfg: &TrainConfig, device: &Device) -> Result<Self> {
        Self::items(set, cfg, cfg.standing_stats, true, 0x57a7, device)
    }

    fn items(
        set: &Dataset,
        cfg: &TrainConfig,
        count: usize,
        augment: bool,
        salt: u64,
        device: &Device,
    ) -> Result<Self> {
        let base = loader_options(cfg);
        let opts = LoaderOptions {
            workers: 1,
            prefetch: 1,
            seed: cfg.seed ^ salt,
            batches: Some(count),
            balanced: false,
            sample: SampleOptions {
                augment,
                ..base.sample
            },
            ..base
        };
        let mut cache = ClipCache::new(opts.cache_bytes);
        let mut batches = Vec::new();
        for b in 0..count {
            let items = (0..cfg.batch)
                .map(|i| make_item(set, &mut cache, &opts, (b * cfg.batch + i) as u64))
                .collect::<data::Result<Vec<_>>>()?;
            batches.push(collate(&items, cfg.size, device));
        }
        Ok(Self { batches })
    }
}
