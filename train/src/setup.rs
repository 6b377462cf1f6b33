//! A run's setup: the training and validation datasets, the perceptual network, and the
//! networks and optimisers of a new run (from `--init` or freshly) or a resumed one (from its
//! latest checkpoint).

use std::collections::BTreeMap;

use burn::prelude::*;
use data::{Dataset, DatasetKind, PreparedIndex, Split};
use model::{Checkpoint, Discriminator, LpipsAlex, Vgg19};

use crate::collective::GradientSum;
use crate::losses::Perceptual;
use crate::run::Run;
use crate::run_dir::{self, TrainState};
use crate::stage::TrainStage;
use crate::{Adam, Error, PerceptualNet, Result, Stage, TrainOptions};

/// The training and validation datasets: Holynski's validation split when it has one, else the
/// last `holdout` clips.
pub(crate) fn datasets(opts: &TrainOptions) -> Result<(Dataset, Dataset)> {
    let cfg = &opts.config;
    let prepared = match &opts.prepared {
        Some(dir) => Some(PreparedIndex::open(dir)?),
        None if PreparedIndex::exists(&opts.root) => Some(PreparedIndex::open(&opts.root)?),
        None => None,
    };
    let mut train = open_dataset(opts, Split::Train, prepared.as_ref())?;
    let val = match opts.dataset {
        DatasetKind::Holynski if opts.root.join("validation").is_dir() => {
            Some(open_dataset(opts, Split::Validation, prepared.as_ref())?)
        }
        _ => None,
    };
    let val = match val {
        Some(v) => v,
        None => {
            let n = train.clips.len();
            if cfg.holdout == 0 || cfg.holdout >= n {
                // Too few clips to hold any out: validate on the training clips (unaugmented).
                train.clone()
            } else {
                let mut v = train.clone();
                v.clips = train.clips.split_off(n - cfg.holdout);
                v
            }
        }
    };
    if matches!(cfg.stage, Stage::Background | Stage::Joint) {
        for c in train.clips.iter().chain(&val.clips) {
            if c.background.is_none() {
                let hint = match &opts.prepared {
                    Some(dir) => format!(
                        "{} has none for it: run `slr prepare` again with --out {}",
                        dir.display(),
                        dir.display()
                    ),
                    None => format!(
                        "run `slr prepare --root {}` first (with `--out DIR`, then train with `--prepared DIR`)",
                        opts.root.display()
                    ),
                };
                return Err(Error::NoBackground {
                    clip: c.id.clone(),
                    stage: cfg.stage.name(),
                    hint,
                });
            }
        }
    }
    if train.clips.iter().any(|c| c.split == Split::Test) {
        tracing::warn!(
            "training on {}: the paper uses these scenes as its test set, so an evaluation on them afterwards is not a held-out result",
            opts.root.display()
        );
    }
    Ok((train, val))
}

/// One split, with what `slr prepare` wrote (backgrounds; the clips it marked as failed left
/// out) and a quick check (headers, frame counts) of the clips no index lists: a broken clip is
/// left out with one warning before the first iteration, not met hours into the run.
fn open_dataset(
    opts: &TrainOptions,
    split: Split,
    prepared: Option<&PreparedIndex>,
) -> Result<Dataset> {
    let ds = Dataset::open(opts.dataset, &opts.root, split)?;
    let (ds, mut left_out) = match prepared {
        Some(p) => ds.with_prepared(p)?,
        None => (ds, data::ClipCheck::default()),
    };
    let mut bar: Option<indicatif::ProgressBar> = None;
    let (ds, checked) = ds.check_clips(prepared, |k, total| {
        if opts.progress && total > 1 {
            let b = bar.get_or_insert_with(|| {
                let b = indicatif::ProgressBar::new(total as u64);
                b.set_message("checking clips");
                b
            });
            b.set_position(k as u64);
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    left_out.skipped.extend(checked.skipped);
    if !left_out.skipped.is_empty() {
        tracing::warn!("{}: {}", opts.root.display(), left_out.summary(5));
    }
    if ds.clips.is_empty() {
        return Err(Error::Data(data::Error::Layout {
            path: opts.root.clone(),
            reason: format!("no clip is left to train on: {}", left_out.summary(5)),
        }));
    }
    Ok(ds)
}

/// The frozen perceptual network the config asks for: VGG19 from `--perceptual`, or from the
/// `--init` checkpoint `init` when it has one (`loss_function.*`), or random weights when asked
/// for explicitly; AlexNet from the LPIPS weights.
fn perceptual(opts: &TrainOptions, init: Option<&Checkpoint>) -> Result<Option<Perceptual>> {
    let device = &opts.device;
    Ok(match opts.config.perceptual_net {
        PerceptualNet::None => None,
        PerceptualNet::Vgg19 => {
            let vgg = match (&opts.perceptual_weights, init) {
                (Some(p), _) if crate::config::is_random(p) => {
                    tracing::warn!(
                        "the perceptual loss runs on a VGG19 with random weights: its cost is the official one, its values mean nothing (timing and smoke runs only)"
                    );
                    Vgg19::random(opts.config.seed, device)?
                }
                (Some(p), _) => Vgg19::load(&Checkpoint::open(p)?, device)?,
                (None, Some(c)) if c.keys().any(|k| k.starts_with(model::VGG_PREFIX)) => {
                    Vgg19::load(c, device)?
                }
                _ => {
                    return Err(Error::Usage(
                        "perceptual_net = \"vgg19\" needs VGG19 weights: --perceptual FILE (a torchvision vgg19 .pth or an official checkpoint with loss_function.* keys), or perceptual_net = \"alex\"".into(),
                    ));
                }
            };
            Some(Perceptual::Vgg(Box::new(vgg.no_grad())))
        }
        PerceptualNet::Alex => {
            let path = match &opts.perceptual_weights {
                Some(p) => p.clone(),
                None => data::shared_path("weights/lpips_alex_v0.1.safetensors")?,
            };
            Some(Perceptual::Alex(Box::new(
                LpipsAlex::load(&Checkpoint::open(&path)?, device)?.no_grad(),
            )))
        }
    })
}

impl<S: TrainStage> Run<S> {
    /// A new run of `stage` from the merged `--init` checkpoint `init` (keys it lacks
    /// initialised freshly), or from fresh weights.
    pub fn start(opts: &TrainOptions, stage: S, init: Option<Checkpoint>) -> Result<Self> {
        let cfg = &opts.config;
        let device = &opts.device;
        let initialised = init.is_some();
        let perceptual = perceptual(opts, init.as_ref())?;
        let ckpt = match init {
            Some(c) => c.or_fresh(cfg.seed),
            None => Checkpoint::fresh(cfg.seed, None),
        };
        let generator = stage.load(&ckpt, &cfg.network, device)?;
        let fresh: Vec<String> = ckpt.generated_keys();
        if initialised && !fresh.is_empty() {
            let mut nets: Vec<&str> = fresh
                .iter()
                .map(|k| k.split('.').next().unwrap_or(""))
                .collect();
            nets.dedup();
            tracing::info!("initialised freshly (not in --init): {}", nets.join(", "));
        }
        let keys_g = ckpt.used_keys();
        let (discriminator, keys_d) = match stage.discriminator_channels() {
            Some(channels) if cfg.gan => {
                let fresh_d;
                let dc = if ckpt
                    .keys()
                    .any(|k| k.starts_with(model::DISCRIMINATOR_PREFIX))
                {
                    &ckpt
                } else {
                    fresh_d = Checkpoint::fresh(cfg.seed ^ 0xd15c, None);
                    &fresh_d
                };
                let d = Discriminator::load_channels(dc, channels, device)?;
                let keys: Vec<String> = dc
                    .used_keys()
                    .into_iter()
                    .filter(|k| k.starts_with(model::DISCRIMINATOR_PREFIX))
                    .collect();
                (Some(d), keys)
            }
            _ => (None, Vec::new()),
        };
        // Keys of `--init` that this stage's network does not read, beyond the families other
        // parts of a run keep (discriminator, VGG19, motion translator, Z statistics): a
        // checkpoint of another architecture or stage would otherwise start half-used in
        // silence. (Missing keys are created freshly, and said above.)
        let unexpected = model::unexpected_keys(&ckpt);
        if initialised && !unexpected.is_empty() {
            tracing::warn!(
                "{}: {} key(s) the {} stage does not read (e.g. '{}')",
                ckpt.path().display(),
                unexpected.len(),
                cfg.stage.name(),
                unexpected[0]
            );
        }
        Ok(Self {
            stage,
            cfg: cfg.clone(),
            generator,
            keys_g,
            discriminator,
            keys_d,
            adam_g: Adam::new((cfg.beta1, cfg.beta2), cfg.epsilon),
            adam_d: Adam::new((cfg.beta1, cfg.beta2), cfg.epsilon),
            state: TrainState {
                iteration: 0,
                lr_g: cfg.lr_g,
                lr_d: cfg.lr_d,
                adam_g_step: 0,
                adam_d_step: 0,
                region_weights: (cfg.fluid_region, cfg.rock_region),
                best_validation: None,
                best_iteration: None,
                stage: cfg.stage.name().into(),
            },
            perceptual,
            gradient_sum: GradientSum::Gather(device.clone().inner()),
            device: device.clone(),
            replicas: Vec::new(),
        })
    }

    /// The run in `opts.out` continued from its latest checkpoint (after repairing what an
    /// interrupted save left, and cutting the logs back to that checkpoint's iteration).
    pub fn resume(opts: &TrainOptions, stage: S) -> Result<Self> {
        let cfg = &opts.config;
        let device = &opts.device;
        // The run's own latest checkpoint (a folder without one is no run to resume, even if it
        // holds a checkpoint's files itself).
        for repaired in run_dir::repair(&opts.out)? {
            tracing::warn!("{}: {repaired}", opts.out.display());
        }
        let loaded = run_dir::load(&run_dir::latest(&opts.out)?)?;
        run_dir::truncate_logs(&opts.out, loaded.state.iteration)?;
        if loaded.state.stage != cfg.stage.name() {
            return Err(Error::StageMismatch {
                path: opts.out.clone(),
                found: loaded.state.stage.clone(),
                expected: cfg.stage.name(),
            });
        }
        let perceptual = perceptual(opts, None)?;
        let generator = stage.load(&loaded.generator, &cfg.network, device)?;
        let keys_g = loaded.generator.used_keys();
        let (discriminator, keys_d) = match (&loaded.discriminator, stage.discriminator_channels())
        {
            (Some(dc), Some(channels)) if cfg.gan => (
                Some(Discriminator::load_channels(dc, channels, device)?),
                dc.used_keys(),
            ),
            (None, Some(_)) if cfg.gan => {
                return Err(Error::file(
                    &opts.out,
                    "the checkpoint has no discriminator but the config trains with the GAN",
                ));
            }
            _ => (None, Vec::new()),
        };
        let plain = device.clone().inner();
        let split = |prefix: &str| -> BTreeMap<String, model::RawTensor> {
            loaded
                .optimizer
                .iter()
                .filter_map(|(k, t)| k.strip_prefix(prefix).map(|s| (s.to_string(), t.clone())))
                .collect()
        };
        let mut adam_g = Adam::new((cfg.beta1, cfg.beta2), cfg.epsilon);
        adam_g.restore(&split("g."), loaded.state.adam_g_step, &plain);
        let mut adam_d = Adam::new((cfg.beta1, cfg.beta2), cfg.epsilon);
        adam_d.restore(&split("d."), loaded.state.adam_d_step, &plain);
        Ok(Self {
            stage,
            cfg: cfg.clone(),
            generator,
            keys_g,
            discriminator,
            keys_d,
            adam_g,
            adam_d,
            state: loaded.state,
            perceptual,
            gradient_sum: GradientSum::Gather(device.clone().inner()),
            device: device.clone(),
            replicas: Vec::new(),
        })
    }
}
