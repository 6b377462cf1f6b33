//! The training loop: batches from the loader, the stage's forward and losses, the GAN step,
//! two Adam optimisers, checkpoints, resume, validation, logs and plots.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::prelude::*;
use data::{
    Batch, ClipCache, Dataset, DatasetKind, Loader, LoaderOptions, PreparedIndex, SampleOptions,
    Split, collate, make_item,
};
use model::{
    Checkpoint, Discriminator, LpipsAlex, MotionTranslator, Triplet, Vgg19, feature_matching_loss,
    hinge_discriminator_loss, hinge_generator_loss, noise, tensor_from_vec, tensor_to_vec,
};
use sim::MotionField;

use crate::collective::GradientSum;
use crate::losses::{Perceptual, end_point_error, l1, smooth_l1, total_variation};
use crate::nets::{StageGenerator, merge, merge_checkpoints, replica};
use crate::report::{Reporter, validation_text};
use crate::run_dir::{self, TrainState};
use crate::{Adam, Error, PerceptualNet, Result, RunInputs, Stage, TrainConfig};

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

/// Batches drawn once and reused: the validation items (unaugmented, from the held-out clips)
/// or the standing pass's training items (augmented as in training).
struct FixedBatches {
    batches: Vec<Batch>,
}

/// Everything that changes during a run.
struct Run {
    cfg: TrainConfig,
    generator: StageGenerator,
    keys_g: Vec<String>,
    discriminator: Option<Discriminator>,
    keys_d: Vec<String>,
    adam_g: Adam,
    adam_d: Adam,
    state: TrainState,
    perceptual: Option<Perceptual>,
    /// Finetune stage: the frozen motion translator (eval mode, plain device).
    motion: Option<MotionTranslator>,
    /// The main (autodiff) device.
    device: Device,
    /// The other devices of a data-parallel run.
    replicas: Vec<Replica>,
    /// How a data-parallel step sums its shards' gradients.
    gradient_sum: GradientSum,
}

/// A device of a data-parallel run besides the main one, with its copy of the frozen
/// perceptual network.
struct Replica {
    device: Device,
    perceptual: Option<Perceptual>,
}

/// The networks and settings one device's forward uses: the main ones or a replica's.
struct Nets<'a> {
    cfg: &'a TrainConfig,
    region_weights: (f32, f32),
    generator: &'a StageGenerator,
    perceptual: Option<&'a Perceptual>,
    motion: Option<&'a MotionTranslator>,
}

/// What one shard of a step gives: the loss values and the gradients of the generator and of
/// the discriminator (of the losses divided by the number of shards).
struct ShardGrads {
    values: BTreeMap<String, f32>,
    generator: GradientsParams,
    discriminator: Option<GradientsParams>,
}

/// Where a finetune run keeps its frozen motion translator.
const MOTION_FILE: &str = "motion.safetensors";

/// Trains as `opts` says.
pub fn train(opts: &TrainOptions) -> Result<Summary> {
    let cfg = &opts.config;
    cfg.check().map_err(Error::Usage)?;
    if !opts.device.is_autodiff() {
        return Err(Error::Usage(
            "training needs an autodiff device (e.g. Device::flex().autodiff())".into(),
        ));
    }
    crate::keep_freed_memory();
    let parts = 1 + opts.replicas.len();
    if opts.replicas.iter().any(|d| !d.is_autodiff()) {
        return Err(Error::Usage(
            "data-parallel training needs autodiff devices".into(),
        ));
    }
    if !cfg.batch.is_multiple_of(parts) {
        return Err(Error::Usage(format!(
            "batch {} does not split evenly over {parts} devices",
            cfg.batch
        )));
    }
    if opts.resume && opts.overwrite {
        return Err(Error::Usage(
            "--resume continues a run and --overwrite replaces it: give one".into(),
        ));
    }
    let holds_something = std::fs::read_dir(&opts.out).is_ok_and(|mut d| d.next().is_some());
    if !opts.resume && holds_something {
        if !opts.overwrite {
            return Err(Error::file(
                &opts.out,
                "the folder is not empty (an earlier run?): --resume continues that run, \
                 --overwrite replaces it, or choose another --out",
            ));
        }
        if !opts.out.join("checkpoints").is_dir() && !opts.out.join("log.jsonl").is_file() {
            return Err(Error::file(
                &opts.out,
                "--overwrite replaces a run directory, and this folder holds no run: \
                 nothing is removed",
            ));
        }
        std::fs::remove_dir_all(&opts.out).map_err(|e| Error::file(&opts.out, e))?;
    }
    let created = !opts.out.exists();
    std::fs::create_dir_all(&opts.out).map_err(|e| Error::file(&opts.out, e))?;
    let result = run(opts);
    if result.is_err() && created && !opts.out.join("checkpoints").exists() {
        // A start that failed before anything worth keeping leaves no run directory behind.
        let empty = std::fs::read_dir(&opts.out).is_ok_and(|d| {
            d.flatten()
                .all(|e| e.file_name() == "config.toml" || e.file_name() == MOTION_FILE)
        });
        if empty {
            let _ = std::fs::remove_dir_all(&opts.out);
        }
    }
    result
}

/// [`train`] once the run directory exists.
fn run(opts: &TrainOptions) -> Result<Summary> {
    let cfg = &opts.config;
    let (train_set, val_set) = datasets(opts)?;
    crate::memory::note("datasets opened");
    let mut run = if opts.resume {
        resume(opts)?
    } else {
        start(opts)?
    };
    crate::memory::note("networks loaded");
    run.replicas = opts
        .replicas
        .iter()
        .map(|d| Replica {
            device: d.clone(),
            perceptual: run.perceptual.clone().map(|p| p.fork(d)),
        })
        .collect();
    if !opts.replicas.is_empty() {
        let devices: Vec<Device> = std::iter::once(opts.device.clone())
            .chain(opts.replicas.iter().cloned())
            .collect();
        run.gradient_sum = GradientSum::for_devices(&devices);
    }
    // The config with what the run reads: `--resume RUN` needs nothing retyped.
    let stored = TrainConfig {
        inputs: Some(
            RunInputs {
                dataset: opts.dataset,
                root: opts.root.clone(),
                prepared: opts.prepared.clone(),
                perceptual_weights: opts.perceptual_weights.clone(),
            }
            .absolute(),
        ),
        ..cfg.clone()
    };
    run_dir::write_atomic(&opts.out.join("config.toml"), stored.to_toml().as_bytes())?;
    let eval_device = opts.device.clone().inner();
    let validation = FixedBatches::validation(&val_set, cfg, &eval_device)?;
    crate::memory::note("validation items drawn");
    // No items (and no pass) when `standing_stats` is 0.
    let standing = FixedBatches::standing(&train_set, cfg, &opts.device)?;
    crate::memory::note("standing items drawn");
    if !opts.resume {
        // (A resumed run's checkpoint was saved right after its standing pass.)
        run.standing(&standing)?;
        crate::memory::note("standing pass");
    }
    // A new run logs its iteration-0 validation (the starting point of `validation.png`); a
    // resumed one has it already.
    let (first_val, first_line) =
        run.validate(&validation, (!opts.resume).then_some((&opts.out, 0)))?;
    crate::memory::note("first validation");
    let total = cfg.max_epochs * cfg.epoch_iters;
    let end = opts.max_iters.map_or(total, |m| m.min(total));
    let start_iter = run.state.iteration;
    let loader = Loader::new(
        Arc::new(train_set),
        LoaderOptions {
            batches: Some(end.saturating_sub(start_iter)),
            first_batch: start_iter,
            ..loader_options(cfg)
        },
        &opts.device,
    );
    let mut report = Reporter::new(opts.progress, opts.log_every, start_iter, end);
    if let Some(line) = &first_line {
        report.line(&validation_text(line, false));
    }
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(opts.out.join("log.jsonl"))
        .map_err(|e| Error::file(&opts.out, e))?;
    let mut last_checkpoint = if start_iter > 0 {
        run_dir::latest(&opts.out)?
    } else {
        PathBuf::new()
    };
    let mut last_val = first_val;
    for batch in loader {
        let batch = batch?;
        let t0 = Instant::now();
        let iteration = run.state.iteration + 1;
        let terms = run.step(&batch, iteration)?;
        crate::memory::note(&format!("iteration {iteration}"));
        run.state.iteration = iteration;
        let mut line = serde_json::Map::new();
        line.insert("iteration".into(), iteration.into());
        for (k, v) in &terms {
            line.insert(k.clone(), serde_json::json!(v));
        }
        line.insert("lr_g".into(), run.state.lr_g.into());
        line.insert("lr_d".into(), run.state.lr_d.into());
        line.insert("seconds".into(), t0.elapsed().as_secs_f64().into());
        writeln!(log, "{}", serde_json::Value::Object(line))
            .map_err(|e| Error::file(&opts.out, e))?;
        report.step(iteration, &terms);
        let epoch_end = iteration.is_multiple_of(cfg.epoch_iters);
        if epoch_end {
            run.end_of_epoch(iteration / cfg.epoch_iters);
        }
        if epoch_end || iteration.is_multiple_of(cfg.checkpoint_every) || iteration == end {
            run.standing(&standing)?;
            let line;
            (last_val, line) = run.validate(&validation, Some((&opts.out, iteration)))?;
            let better = run.state.best_validation.is_none_or(|b| last_val < b);
            if let Some(line) = &line {
                report.line(&validation_text(line, better));
            }
            if better {
                run.state.best_validation = Some(last_val);
                run.state.best_iteration = Some(iteration);
            }
            last_checkpoint = run.save(&opts.out)?;
            if better {
                run_dir::mark_best(&opts.out, &last_checkpoint)?;
            }
            run_dir::prune(&opts.out, 2);
            crate::plot::plot_run(&opts.out);
        }
    }
    report.finish();
    if run.state.iteration < end {
        return Err(Error::LoaderStopped {
            iteration: run.state.iteration,
            end,
        });
    }
    if last_checkpoint.as_os_str().is_empty() {
        last_checkpoint = run.save(&opts.out)?;
    }
    Ok(Summary {
        iterations: run.state.iteration,
        checkpoint: last_checkpoint,
        validation: (first_val, last_val),
        best_validation: run.state.best_validation.unwrap_or(last_val),
    })
}

/// The training and validation datasets: Holynski's validation split when it has one, else the
/// last `holdout` clips.
fn datasets(opts: &TrainOptions) -> Result<(Dataset, Dataset)> {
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
                return Err(Error::Usage(format!(
                    "clip '{}' has no averaged background (the {} stage trains against it): {hint}",
                    c.id,
                    cfg.stage.name(),
                )));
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

/// The motion translator's keys.
const MOTION_PREFIX: &str = "motion_predictor.";

/// Loads the frozen motion translator of a finetune run from the `--init` file that has one,
/// writes it into the run directory, and returns it with the other `--init` files, opened.
fn finetune_motion(opts: &TrainOptions) -> Result<(MotionTranslator, Vec<(Checkpoint, PathBuf)>)> {
    let mut motion = None;
    let mut rest = Vec::new();
    for p in &opts.init {
        let p = run_dir::init_file(p)?;
        let c = Checkpoint::open(&p)?;
        if motion.is_none() && c.keys().any(|k| k.starts_with(MOTION_PREFIX)) {
            motion = Some(c);
        } else {
            rest.push((c, p));
        }
    }
    let Some(c) = motion else {
        return Err(Error::Usage(
            "the finetune stage needs a trained motion translator: pass its checkpoint (official motion .pth or an `slr train --stage motion` generator.safetensors) in --init, beside the stage-1 checkpoint".into(),
        ));
    };
    let plain = opts.device.clone().inner();
    let net = MotionTranslator::load(&c, &plain)?;
    let keys: Vec<String> = c
        .used_keys()
        .into_iter()
        .filter(|k| k.starts_with(MOTION_PREFIX))
        .collect();
    let out = opts.out.join(MOTION_FILE);
    Checkpoint::from_tensors(&out, model::state_dict(&net, &keys), c.options().cloned())
        .save_safetensors(&out, |_| true, &[])?;
    Ok((net, rest))
}

fn start(opts: &TrainOptions) -> Result<Run> {
    let cfg = &opts.config;
    let device = &opts.device;
    let (motion, init) = if cfg.stage == Stage::Finetune {
        let (m, rest) = finetune_motion(opts)?;
        (Some(m), (!rest.is_empty()).then(|| merge(rest)))
    } else if opts.init.is_empty() {
        (None, None)
    } else {
        (None, Some(merge_checkpoints(&opts.init)?))
    };
    let initialised = init.is_some();
    let perceptual = perceptual(opts, init.as_ref())?;
    let ckpt = match init {
        Some(c) => c.or_fresh(cfg.seed),
        None => Checkpoint::fresh(cfg.seed, None),
    };
    let generator = StageGenerator::load(cfg.stage, &ckpt, device)?;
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
    let (discriminator, keys_d) = if cfg.gan && cfg.stage != Stage::Background {
        let dc = if ckpt
            .keys()
            .any(|k| k.starts_with(model::DISCRIMINATOR_PREFIX))
        {
            ckpt
        } else {
            Checkpoint::fresh(cfg.seed ^ 0xd15c, None)
        };
        let d = Discriminator::load_channels(&dc, disc_channels(cfg.stage), device)?;
        let keys: Vec<String> = dc
            .used_keys()
            .into_iter()
            .filter(|k| k.starts_with(model::DISCRIMINATOR_PREFIX))
            .collect();
        (Some(d), keys)
    } else {
        (None, Vec::new())
    };
    Ok(Run {
        cfg: cfg.clone(),
        generator,
        keys_g,
        discriminator,
        keys_d,
        adam_g: Adam::new((cfg.beta1, cfg.beta2), cfg.epsilon),
        adam_d: Adam::new((cfg.beta1, cfg.beta2), cfg.epsilon),
        motion,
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

fn resume(opts: &TrainOptions) -> Result<Run> {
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
        return Err(Error::Usage(format!(
            "{} holds a '{}' run, not '{}'",
            opts.out.display(),
            loaded.state.stage,
            cfg.stage.name()
        )));
    }
    let perceptual = perceptual(opts, None)?;
    let generator = StageGenerator::load(cfg.stage, &loaded.generator, device)?;
    let keys_g = loaded.generator.used_keys();
    let (discriminator, keys_d) = match (
        &loaded.discriminator,
        cfg.gan && cfg.stage != Stage::Background,
    ) {
        (Some(dc), true) => (
            Some(Discriminator::load_channels(
                dc,
                disc_channels(cfg.stage),
                device,
            )?),
            dc.used_keys(),
        ),
        (None, true) => {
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
    let motion = if cfg.stage == Stage::Finetune {
        let path = opts.out.join(MOTION_FILE);
        Some(MotionTranslator::load(&Checkpoint::open(&path)?, &plain)?)
    } else {
        None
    };
    Ok(Run {
        cfg: cfg.clone(),
        generator,
        keys_g,
        discriminator,
        keys_d,
        adam_g,
        adam_d,
        state: loaded.state,
        perceptual,
        motion,
        gradient_sum: GradientSum::Gather(device.clone().inner()),
        device: device.clone(),
        replicas: Vec::new(),
    })
}

/// The noise seed of iteration `it` (a resumed run draws the same noise).
fn noise_seed(seed: u64, it: usize) -> u64 {
    (seed ^ 0x9e37_79b9_7f4a_7c15)
        .wrapping_mul(0x0100_0000_01b3)
        .wrapping_add(it as u64)
}

/// The discriminator's input channels: flows for the motion stage, images otherwise.
fn disc_channels(stage: Stage) -> usize {
    if stage == Stage::Motion { 2 } else { 3 }
}

/// Where the fluid moves: `|M| >= 0.1 mean |M|` per item, as the official motion model derives
/// its mask input from the ground-truth motion. `[B, 2, W, W] -> [B, 1, W, W]` in {0, 1}.
fn moving_mask(flow: Tensor<4>) -> Tensor<4> {
    let [b, _, h, w] = flow.dims();
    let speed = flow.powi_scalar(2).sum_dim(1).sqrt();
    let mean = speed
        .clone()
        .reshape([b, h * w])
        .mean_dim(1)
        .reshape([b, 1, 1, 1]);
    speed.greater_equal(mean * 0.1).float()
}

/// The motion translator's input `[I_s in [-1, 1], moving mask, hint]`, `[B, 6, W, W]`.
fn motion_input(batch: &Batch) -> Tensor<4> {
    Tensor::cat(
        vec![
            batch.frames[0].clone(),
            moving_mask(batch.flow.clone()),
            batch.hint.clone(),
        ],
        1,
    )
}

/// The batch as a training triplet, with `D_f = Euler(M, t - s)` and `D_b = Euler(-M, e + 1 - t)`
/// per item (`[B, 2, W, W]`, on the batch's device).
fn triplet(batch: &Batch) -> Result<Triplet> {
    triplet_with(batch, tensor_to_vec(batch.flow.clone()))
}

/// [`triplet`] with the motion `flow` (planar `[B, 2, W, W]`) instead of the batch's.
fn triplet_with(batch: &Batch, flow: Vec<f32>) -> Result<Triplet> {
    let device = &batch.flow.device();
    let [b, _, h, w] = batch.flow.dims();
    let (mut fwd, mut bwd) = (
        Vec::with_capacity(flow.len()),
        Vec::with_capacity(flow.len()),
    );
    for (i, &[s, t, e]) in batch.index.iter().enumerate() {
        let planar = flow[i * 2 * h * w..(i + 1) * 2 * h * w].to_vec();
        let m = MotionField::from_planar(w, h, planar.clone())?;
        let neg = MotionField::from_planar(w, h, planar.iter().map(|v| -v).collect())?;
        fwd.extend_from_slice(sim::euler_displacement(&m, t - s).as_planar());
        bwd.extend_from_slice(sim::euler_displacement(&neg, e + 1 - t).as_planar());
    }
    Ok(Triplet {
        start: batch.frames[0].clone(),
        end: batch.frames[2].clone(),
        disp_fwd: tensor_from_vec(fwd, [b, 2, h, w], device),
        disp_bwd: tensor_from_vec(bwd, [b, 2, h, w], device),
        index: batch.index.clone(),
    })
}

/// Where the official labels say: `(moving, rock and moving)` masks from the alpha labels
/// (1 moving fluid, 0.25 moving rock, 0.5 static).
fn label_masks(label: Tensor<4>) -> (Tensor<4>, Tensor<4>) {
    let moving = (label.clone() - 0.5).abs().greater_elem(0.01).float();
    let rock = (label - 0.25).abs().lower_elem(0.01).float();
    (moving, rock)
}

/// The noise seed of shard `i` of a data-parallel step (shard 0 draws what a one-device run
/// draws).
fn replica_seed(seed: u64, i: usize) -> u64 {
    if i == 0 {
        seed
    } else {
        seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
    }
}

/// One shard of a step: the forward and loss terms (stopping at a non-finite one), the
/// generator's gradients, and the discriminator's from the same (pre-update) discriminator on
/// the detached prediction. Each loss is divided by `parts` before backpropagation, so the
/// shards' gradients sum to those of the whole batch's mean loss.
fn shard_step(
    nets: &Nets,
    discriminator: Option<&Discriminator>,
    batch: &Batch,
    iteration: usize,
    parts: usize,
    seed: u64,
) -> Result<ShardGrads> {
    noise::reseed(seed, nets.cfg.noise);
    let clock = Instant::now();
    let f = nets.forward(batch)?;
    let forward_s = clock.elapsed().as_secs_f64();
    let mut terms = f.terms;
    if let Some(d) = discriminator {
        // The generator's terms through a copy of the discriminator whose parameters are
        // constants: its backward stops at the prediction (no discriminator weight gradients,
        // which the generator's optimiser would drop) and the real pass records no graph.
        // Like the official step, one `discriminate` here and one in the discriminator's step
        // (one power iteration each).
        let frozen = d.clone().no_grad();
        let (fake, real) = frozen.discriminate(f.pred.clone(), f.target.clone());
        terms.push(("gan", hinge_generator_loss(&fake)));
        terms.push((
            "gan_feat",
            feature_matching_loss(&fake, &real, nets.cfg.lambda_feat),
        ));
    }
    let mut values = BTreeMap::new();
    let finite = |term: &str, v: f32| {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(Error::NonFinite {
                iteration,
                term: term.into(),
                value: v,
            })
        }
    };
    for (name, t) in &terms {
        values.insert((*name).to_string(), finite(name, scalar(t))?);
    }
    let total = terms
        .into_iter()
        .map(|(_, t)| t)
        .reduce(|a, b| a + b)
        .expect("at least one loss term");
    values.insert("total".into(), scalar(&total));
    let share = |loss: Tensor<1>| {
        if parts > 1 { loss / parts as f32 } else { loss }
    };
    let losses_s = clock.elapsed().as_secs_f64() - forward_s;
    let generator = nets.generator.gradients(share(total).backward());
    let backward_s = clock.elapsed().as_secs_f64() - forward_s - losses_s;
    let discriminator = match discriminator {
        Some(d) => {
            let (fake, real) = d.discriminate(f.pred.detach(), f.target);
            let loss_d = hinge_discriminator_loss(&fake, &real);
            values.insert(
                "discriminator".into(),
                finite("discriminator", scalar(&loss_d))?,
            );
            Some(GradientsParams::from_grads(share(loss_d).backward(), d))
        }
        None => None,
    };
    tracing::debug!(
        "iteration {iteration}: forward {forward_s:.2} s, losses {losses_s:.2} s, backward \
         {backward_s:.2} s, discriminator step {:.2} s",
        clock.elapsed().as_secs_f64() - forward_s - losses_s - backward_s
    );
    Ok(ShardGrads {
        values,
        generator,
        discriminator,
    })
}

fn scalar(t: &Tensor<1>) -> f32 {
    tensor_to_vec(t.clone())[0]
}

/// The stage's prediction, its target, and the weighted loss terms.
struct Forward {
    pred: Tensor<4>,
    target: Tensor<4>,
    terms: Vec<(&'static str, Tensor<1>)>,
}

impl Nets<'_> {
    fn image_terms(
        &self,
        pred: Tensor<4>,
        target: Tensor<4>,
        suffix: &'static [&'static str; 2],
        weight: f32,
        terms: &mut Vec<(&'static str, Tensor<1>)>,
    ) {
        terms.push((
            suffix[0],
            l1(pred.clone(), target.clone()) * (self.cfg.l1 * weight),
        ));
        if let (Some(p), true) = (&self.perceptual, self.cfg.perceptual > 0.0) {
            terms.push((
                suffix[1],
                p.distance(pred, target) * (self.cfg.perceptual * weight),
            ));
        }
    }

    fn forward(&self, batch: &Batch) -> Result<Forward> {
        let [start, middle, _] = batch.frames.clone();
        let mut terms = Vec::new();
        let (pred, target) = match &self.generator {
            StageGenerator::Fluid(net) => {
                let x = self.fluid_triplet(batch)?;
                let pred = net.forward_train(&x)?;
                self.image_terms(
                    pred.clone(),
                    middle.clone(),
                    &["l1", "perceptual"],
                    1.0,
                    &mut terms,
                );
                (pred, middle)
            }
            StageGenerator::Background(net) => {
                let pred = net.background(start);
                self.image_terms(
                    pred.clone(),
                    batch.background.clone(),
                    &["l1", "perceptual"],
                    1.0,
                    &mut terms,
                );
                (pred, batch.background.clone())
            }
            StageGenerator::Joint(net) => {
                let x = triplet(batch)?;
                let out = net.forward_train(&x)?;
                let c = &self.cfg;
                self.image_terms(
                    out.image.clone(),
                    middle.clone(),
                    &["l1", "perceptual"],
                    1.0,
                    &mut terms,
                );
                if c.mv > 0.0 {
                    self.image_terms(
                        out.background.clone(),
                        batch.background.clone(),
                        &["l1_bg", "perceptual_bg"],
                        c.mv,
                        &mut terms,
                    );
                }
                if c.atv > 0.0 {
                    terms.push((
                        "alpha_tv",
                        (total_variation(out.alpha_fluid_logit.clone())
                            + total_variation(out.alpha_b.clone()))
                            * c.atv,
                    ));
                }
                if c.adc > 0.0 {
                    let m = out.landed.clone();
                    let e = smooth_l1(
                        out.splatted_alpha.clone().detach() * m.clone(),
                        out.refined_alpha_logit.clone() * m,
                        c.gamma_smoothl1,
                    );
                    terms.push(("alpha_consistency", e.mean() * c.adc));
                }
                let (moving, rock) = label_masks(batch.alpha_label.clone());
                let (fluid_w, rock_w) = self.region_weights;
                if fluid_w > 0.0 {
                    let region = moving.clone() - rock.clone();
                    let e = smooth_l1(
                        out.composite_alpha0.clone() * region.clone(),
                        region,
                        c.gamma_smoothl1,
                    );
                    terms.push(("fluid_region", e.mean() * fluid_w));
                }
                if rock_w > 0.0 {
                    let e = smooth_l1(
                        out.composite_alpha0.clone() * rock.clone(),
                        rock * c.rock_target,
                        c.gamma_smoothl1,
                    );
                    terms.push(("rock_region", e.mean() * rock_w));
                }
                (out.image, middle)
            }
            StageGenerator::Motion(net) => {
                let pred = net.forward(motion_input(batch))?;
                terms.push((
                    "epe",
                    end_point_error(pred.clone(), batch.flow.clone()) * self.cfg.epe,
                ));
                (pred, batch.flow.clone())
            }
        };
        Ok(Forward {
            pred,
            target,
            terms,
        })
    }

    /// The fluid branch's triplet: the ground-truth motion, or for the finetune stage the
    /// frozen motion translator's prediction from the item's online hints.
    fn fluid_triplet(&self, batch: &Batch) -> Result<Triplet> {
        match &self.motion {
            None => triplet(batch),
            Some(m) => {
                // The translator stays on the main plain device (a shard may be elsewhere).
                let input = motion_input(batch).inner();
                let input = match m.devices().first() {
                    Some(d) => input.to_device(d),
                    None => input,
                };
                let flow = m.forward(input)?;
                triplet_with(batch, tensor_to_vec(flow))
            }
        }
    }
}

impl Run {
    /// The main device's networks.
    fn nets(&self) -> Nets<'_> {
        Nets {
            cfg: &self.cfg,
            region_weights: self.state.region_weights,
            generator: &self.generator,
            perceptual: self.perceptual.as_ref(),
            motion: self.motion.as_ref(),
        }
    }

    /// The standing pass: training-mode forwards without gradients over fixed training items,
    /// so the stored batch-norm statistics and spectral-norm vectors follow the current weights
    /// (see [`TrainConfig::standing_stats`]). Deterministic: fixed items, reseeded noise.
    fn standing(&self, items: &FixedBatches) -> Result<()> {
        if items.batches.is_empty() {
            return Ok(());
        }
        noise::reseed(self.cfg.seed ^ 0x57a7_d1e6, self.cfg.noise);
        let generator = self.generator.untracked();
        for b in &items.batches {
            let _ = match &generator {
                StageGenerator::Fluid(net) => net.forward_train(&self.nets().fluid_triplet(b)?)?,
                StageGenerator::Background(net) => net.background(b.frames[0].clone()),
                StageGenerator::Joint(net) => net.forward_train(&triplet(b)?)?.image,
                StageGenerator::Motion(net) => net.forward(motion_input(b))?,
            };
        }
        Ok(())
    }

    /// One iteration; returns the loss values by name (means over the shards of a
    /// data-parallel step).
    fn step(&mut self, batch: &Batch, iteration: usize) -> Result<BTreeMap<String, f32>> {
        let seed = noise_seed(self.cfg.seed, iteration);
        let ShardGrads {
            values,
            generator,
            discriminator,
        } = if self.replicas.is_empty() {
            shard_step(
                &self.nets(),
                self.discriminator.as_ref(),
                batch,
                iteration,
                1,
                seed,
            )?
        } else {
            self.parallel_step(batch, iteration, seed)?
        };
        let clock = Instant::now();
        self.generator = self
            .generator
            .clone()
            .step(&mut self.adam_g, &generator, self.state.lr_g);
        self.state.adam_g_step = self.adam_g.step;
        if let (Some(d), Some(grads)) = (self.discriminator.take(), discriminator) {
            self.discriminator = Some(self.adam_d.step(d, &grads, self.state.lr_d));
            self.state.adam_d_step = self.adam_d.step;
        }
        tracing::debug!(
            "iteration {iteration}: optimiser steps {:.2} s",
            clock.elapsed().as_secs_f64()
        );
        Ok(values)
    }

    /// The shards of `batch` through the main device and every replica at once (one thread
    /// each); the gradients all-reduced (summed in device order) on the main device.
    fn parallel_step(&self, batch: &Batch, iteration: usize, seed: u64) -> Result<ShardGrads> {
        let devices: Vec<Device> = std::iter::once(self.device.clone())
            .chain(self.replicas.iter().map(|r| r.device.clone()))
            .collect();
        let parts = devices.len();
        let shards = batch.shards(&devices).ok_or_else(|| {
            Error::Usage(format!(
                "a batch of {} does not split over {parts} devices",
                batch.len()
            ))
        })?;
        // This step's replicas: the current weights and buffers, in cells of their own.
        let generators: Vec<StageGenerator> = self
            .replicas
            .iter()
            .map(|r| self.generator.replica(&r.device))
            .collect();
        let discriminators: Vec<Option<Discriminator>> = self
            .replicas
            .iter()
            .map(|r| self.discriminator.as_ref().map(|d| replica(d, &r.device)))
            .collect();
        let main = self.nets();
        let results: Vec<Result<ShardGrads>> = std::thread::scope(|scope| {
            let workers: Vec<_> = (1..parts)
                .map(|i| {
                    let nets = Nets {
                        generator: &generators[i - 1],
                        perceptual: self.replicas[i - 1].perceptual.as_ref(),
                        ..self.nets()
                    };
                    let d = discriminators[i - 1].as_ref();
                    let shard = &shards[i];
                    let seed = replica_seed(seed, i);
                    scope.spawn(move || shard_step(&nets, d, shard, iteration, parts, seed))
                })
                .collect();
            let first = shard_step(
                &main,
                self.discriminator.as_ref(),
                &shards[0],
                iteration,
                parts,
                seed,
            );
            std::iter::once(first)
                .chain(
                    workers
                        .into_iter()
                        .map(|w| w.join().unwrap_or(Err(Error::WorkerPanicked { iteration }))),
                )
                .collect()
        });
        let mut values = BTreeMap::new();
        let mut grads_g = Vec::with_capacity(parts);
        let mut grads_d = Vec::with_capacity(parts);
        for r in results {
            let r = r?;
            for (k, v) in r.values {
                *values.entry(k).or_insert(0.0) += v / parts as f32;
            }
            grads_g.push(r.generator);
            grads_d.extend(r.discriminator);
        }
        Ok(ShardGrads {
            values,
            generator: self.generator.all_reduce(grads_g, &self.gradient_sum),
            discriminator: self
                .discriminator
                .as_ref()
                .map(|d| self.gradient_sum.sum(d, grads_d)),
        })
    }

    /// The official per-epoch schedules: learning rates decay every `niter` epochs by
    /// `1 - 1/niter_decay`; the joint stage's region weights by `1 - 1/rock_decay`.
    fn end_of_epoch(&mut self, epoch: usize) {
        let c = &self.cfg;
        if c.niter > 0 && c.niter_decay > 0 && epoch.is_multiple_of(c.niter) {
            let k = 1.0 - 1.0 / c.niter_decay as f64;
            self.state.lr_g *= k;
            self.state.lr_d *= k;
        }
        if c.stage == Stage::Joint && c.rock_decay > 0.0 {
            let k = 1.0 - 1.0 / c.rock_decay;
            self.state.region_weights = (
                self.state.region_weights.0 * k,
                self.state.region_weights.1 * k,
            );
        }
    }

    /// Mean L1 (EPE for the motion stage) of the eval-mode prediction on the validation items;
    /// when `out` is given, also the image metrics of `infer` (PSNR, SSIM, and LPIPS when the
    /// perceptual network is LPIPS AlexNet) into a line of `validation.jsonl`, and a sample grid.
    /// The validation loss; with `out`, its line of `validation.jsonl` too (also returned) and
    /// the sample picture.
    fn validate(
        &self,
        v: &FixedBatches,
        out: Option<(&Path, usize)>,
    ) -> Result<(f64, Option<serde_json::Value>)> {
        let g = self.generator.valid();
        let mut sum = 0.0;
        // The first batch's layers besides prediction and target, for the sample picture:
        // `(name, [B, C, W, W] in [-1, 1])`.
        let mut first: Option<(Tensor<4>, Tensor<4>, Vec<(&str, Tensor<4>)>)> = None;
        let motion_stage = matches!(g, StageGenerator::Motion(_));
        // Sums over the items of PSNR, SSIM and LPIPS, and the item count.
        let mut quality = ([0.0f64; 3], 0usize);
        let lpips = match &self.perceptual {
            Some(Perceptual::Alex(net)) if out.is_some() && !motion_stage => Some(net.valid()),
            _ => None,
        };
        for b in &v.batches {
            let mut layers = Vec::new();
            let (pred, target) = match &g {
                StageGenerator::Fluid(net) => (
                    net.forward_train(&self.nets().fluid_triplet(b)?)?,
                    b.frames[1].clone(),
                ),
                StageGenerator::Background(net) => {
                    (net.background(b.frames[0].clone()), b.background.clone())
                }
                StageGenerator::Joint(net) => {
                    let o = net.forward_train(&triplet(b)?)?;
                    if first.is_none() {
                        let alpha =
                            burn::tensor::activation::sigmoid(o.refined_alpha_logit.clone());
                        layers = vec![
                            ("background", o.background.clone()),
                            ("fluid", o.fluid.clone()),
                            ("alpha", alpha.repeat_dim(1, 3) * 2.0 - 1.0),
                        ];
                    }
                    (o.image, b.frames[1].clone())
                }
                StageGenerator::Motion(net) => (net.forward(motion_input(b))?, b.flow.clone()),
            };
            let err = if motion_stage {
                end_point_error(pred.clone(), target.clone())
            } else {
                l1(pred.clone(), target.clone())
            };
            sum += scalar(&err) as f64;
            if out.is_some() && !motion_stage {
                let unit = |t: Tensor<4>| ((t + 1.0) * 0.5).clamp(0.0, 1.0);
                let (p, t) = (unit(pred.clone()), unit(target.clone()));
                let sum_of = |t: Tensor<1>| {
                    model::tensor_to_vec(t)
                        .iter()
                        .map(|&v| v as f64)
                        .sum::<f64>()
                };
                quality.0[0] += sum_of(infer::psnr(p.clone(), t.clone()));
                quality.0[1] += sum_of(infer::ssim(p, t));
                if let Some(net) = &lpips {
                    quality.0[2] += sum_of(net.forward(pred.clone(), target.clone()));
                }
                quality.1 += pred.dims()[0];
            }
            if first.is_none() {
                if !motion_stage {
                    layers.insert(0, ("input", b.frames[0].clone()));
                }
                first = Some((pred, target, layers));
            }
        }
        let l1v = sum / v.batches.len().max(1) as f64;
        if let Some((dir, iteration)) = out {
            let metric = if motion_stage { "epe" } else { "l1" };
            let mut line = serde_json::json!({ "iteration": iteration, metric: l1v });
            let ([psnr, ssim, lpips_sum], items) = quality;
            if items > 0 {
                let n = items as f64;
                line["psnr"] = (psnr / n).into();
                line["ssim"] = (ssim / n).into();
                if lpips.is_some() {
                    line["lpips"] = (lpips_sum / n).into();
                }
            }
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(dir.join("validation.jsonl"))
                .map_err(|e| Error::file(dir, e))?;
            writeln!(f, "{line}").map_err(|e| Error::file(dir, e))?;
            if let Some((p, t, mut layers)) = first {
                let path = dir.join("samples").join(format!("iter-{iteration:07}.png"));
                if motion_stage {
                    crate::plot::flow_grid(&path, p, t)?;
                } else {
                    // input | prediction | target, then the joint stage's layers.
                    let rest = layers.split_off(layers.len().min(1));
                    let columns: Vec<(&str, Tensor<4>)> = layers
                        .into_iter()
                        .chain([("prediction", p), ("target", t)])
                        .chain(rest)
                        .collect();
                    crate::plot::sample_grid(&path, &columns)?;
                }
            }
            return Ok((l1v, Some(line)));
        }
        Ok((l1v, None))
    }

    fn save(&self, out: &Path) -> Result<PathBuf> {
        let mut optimizer = BTreeMap::new();
        for (k, t) in self.adam_g.state(&self.keys_g) {
            optimizer.insert(format!("g.{k}"), t);
        }
        for (k, t) in self.adam_d.state(&self.keys_d) {
            optimizer.insert(format!("d.{k}"), t);
        }
        let disc = self
            .discriminator
            .as_ref()
            .map(|d| model::state_dict(d, &self.keys_d))
            .unwrap_or_default();
        run_dir::save(
            out,
            self.generator.state_dict(&self.keys_g),
            self.cfg.options(),
            disc,
            optimizer,
            &self.state,
        )
    }
}

/// The training loader's options for `cfg`, from its first batch to the end of its epochs.
fn loader_options(cfg: &TrainConfig) -> LoaderOptions {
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

impl FixedBatches {
    fn validation(set: &Dataset, cfg: &TrainConfig, device: &Device) -> Result<Self> {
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
    fn standing(set: &Dataset, cfg: &TrainConfig, device: &Device) -> Result<Self> {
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
