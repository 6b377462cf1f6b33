//! The training configuration (one TOML per stage in `configs/`), with the official values as
//! defaults.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// What a run trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Stage 1: the fluid branch (encoder + Z + partial-convolution decoder), the single-layer
    /// network, with L1 + perceptual + GAN.
    Fluid,
    /// Stage 2: the background network against each clip's averaged frame.
    Background,
    /// Stage 3: everything jointly, with the alpha encoder and refiner and the alpha losses.
    Joint,
    /// The SPADE U-Net motion translator: `[I_0, moving mask, online hints] -> M`, with
    /// `epe` x end-point error + hinge GAN (a 2-channel discriminator) + feature matching.
    Motion,
    /// The fluid branch fine-tuned on the motion a trained, frozen motion translator predicts
    /// from online hints (instead of the ground-truth motion).
    Finetune,
}

impl Stage {
    /// Its name in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fluid => "fluid",
            Self::Background => "background",
            Self::Joint => "joint",
            Self::Motion => "motion",
            Self::Finetune => "finetune",
        }
    }

    /// Whether the stage's inputs include the motion translator's online hints.
    pub fn needs_hints(self) -> bool {
        matches!(self, Self::Motion | Self::Finetune)
    }
}

/// The network that gives the perceptual loss its features.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PerceptualNet {
    /// The official VGG19 slices (weights from `--perceptual FILE`: an official checkpoint's
    /// `loss_function.*` keys or a torchvision `vgg19` state dict).
    Vgg19,
    /// Deviation: LPIPS AlexNet's five ReLU taps (the weights in `../shared/weights`), for when
    /// no VGG19 is at hand; same per-tap L1 with the official layer weights.
    Alex,
    /// No perceptual term.
    None,
}

/// Every knob of a run. Field names follow the official options where there is one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The stage.
    pub stage: Stage,
    /// Working size W (square crops), pixels. Multiple of 4.
    pub size: usize,
    /// Items per batch.
    pub batch: usize,
    /// Iterations per epoch (the official 500).
    pub epoch_iters: usize,
    /// Epochs to run (`--max-iters` can stop earlier).
    pub max_epochs: usize,
    /// Generator learning rate.
    pub lr_g: f64,
    /// Discriminator learning rate.
    pub lr_d: f64,
    /// Adam beta1 (official 0).
    pub beta1: f64,
    /// Adam beta2 (official 0.9).
    pub beta2: f64,
    /// Adam epsilon (PyTorch's 1e-8; Burn's default would be 1e-5).
    pub epsilon: f64,
    /// Every `niter` epochs both learning rates are multiplied by `1 - 1/niter_decay` (the
    /// official `update_learning_rate`).
    pub niter: usize,
    /// See `niter`.
    pub niter_decay: usize,
    /// Weight of the L1 image term.
    pub l1: f32,
    /// Weight of the perceptual term (official 10).
    pub perceptual: f32,
    /// Which network the perceptual term uses.
    pub perceptual_net: PerceptualNet,
    /// Train with the 2-scale hinge GAN and feature matching.
    pub gan: bool,
    /// Weight of the feature-matching term (official `lambda_feat` 10).
    pub lambda_feat: f32,
    /// Motion stage: weight of the end-point error (official `10.0_EndPointError`).
    pub epe: f32,
    /// Joint stage: weight of the background term against the averaged frame (`MVloss`).
    pub mv: f32,
    /// Joint stage: alpha total variation (`ATVloss`).
    pub atv: f32,
    /// Joint stage: refiner consistency with the splatted alpha (`ADCloss`).
    pub adc: f32,
    /// Joint stage: composite alpha -> 1 on moving non-rock pixels (`FluidRegionloss`).
    pub fluid_region: f32,
    /// Joint stage: composite alpha -> `rock_target` on moving rock pixels (`RockRegionloss`).
    pub rock_region: f32,
    /// After every epoch the two region weights lose `1 / rock_decay` of their value
    /// (`RockRegionlossDecay`; 0 keeps them).
    pub rock_decay: f32,
    /// Target composite alpha on rocks (`RockRegionlosstarget`).
    pub rock_target: f32,
    /// The `gamma` of the official smooth L1, `|d| + gamma (2 sigmoid(5 |d|) - 1)`.
    pub gamma_smoothl1: f32,
    /// NoiseBN draws z ~ N(0, I) in training (false: z = 0, the official `bn_noise_misc`).
    pub noise: bool,
    /// Balanced sampling (9 in 10 items from the shallow list).
    pub balanced: bool,
    /// Write a checkpoint every this many iterations (and at the end).
    pub checkpoint_every: usize,
    /// Clips held out for validation when the dataset has no validation split (the last ones).
    pub holdout: usize,
    /// Validation batches (fixed items of the held-out clips).
    pub validation_batches: usize,
    /// Before every validation and checkpoint, run this many batches of fixed training items
    /// through the generator in training mode without gradients, so the stored batch-norm
    /// statistics (momentum 0.1) and spectral-norm vectors follow the current weights: BigGAN's
    /// "standing statistics", for which the official layers keep `accumulation_counter` but the
    /// official training does not use. 0 (the default) is the official behaviour; short CPU runs
    /// need it, their weights move faster than the running statistics follow.
    pub standing_stats: usize,
    /// Seed of the initialisation, the items and the noise.
    pub seed: u64,
    /// Loader threads.
    pub workers: usize,
    /// The network's sizes (`[network]`): unset, those of the `--init` checkpoint, else the
    /// official ones.
    #[serde(skip_serializing_if = "NetworkSizes::is_unset")]
    pub network: NetworkSizes,
    /// What the run reads (`[inputs]`): a run directory's `config.toml` records it, so that
    /// `slr train --resume RUN` needs nothing retyped; a config file may set it instead of
    /// `--dataset` / `--root`.
    pub inputs: Option<RunInputs>,
}

/// The sizes of the network a run trains (`[network]` in its config), each one over what the
/// `--init` checkpoint holds, else over the official sizes ([`model::SlrConfig::official_v1`],
/// [`model::MotionTranslatorConfig::official`]). A smaller network trains faster on a CPU; the
/// checkpoints it writes load everywhere as themselves (the sizes are read from the weights).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkSizes {
    /// SLR's fluid feature channels (the stages fluid, background, joint, finetune; official 64).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub features: Option<usize>,
    /// SLR's encoder widths, the first seven blocks (official `[32, 32, 32, 64, 64, 64, 64]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_widths: Option<[usize; 7]>,
    /// SLR's "UpDown" widths, the first seven blocks of the background network and both
    /// decoders (official `[64, 128, 256, 256, 128, 128, 128]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub up_down_widths: Option<[usize; 7]>,
    /// The motion translator's base width (the motion stage; official 32).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub num_filters: Option<usize>,
    /// The motion translator's SPADE hidden width (official 128).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spade_hidden: Option<usize>,
}

impl NetworkSizes {
    /// Whether no size is set (the `[network]` table is then left out of a stored config).
    pub fn is_unset(&self) -> bool {
        *self == Self::default()
    }

    /// `base` with the SLR sizes that are set.
    pub fn slr(&self, mut base: model::SlrConfig) -> model::SlrConfig {
        if let Some(f) = self.features {
            base.features = f;
        }
        if let Some(w) = self.encoder_widths {
            base.encoder_widths = w;
        }
        if let Some(w) = self.up_down_widths {
            base.up_down_widths = w;
        }
        base
    }

    /// `base` with the motion translator sizes that are set.
    pub fn translator(
        &self,
        mut base: model::MotionTranslatorConfig,
    ) -> model::MotionTranslatorConfig {
        if let Some(n) = self.num_filters {
            base.num_filters = n;
        }
        if let Some(h) = self.spade_hidden {
            base.spade_hidden = h;
        }
        base
    }
}

/// The data and weights a run reads, as its `config.toml` records them (absolute paths).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunInputs {
    /// The dataset layout.
    pub dataset: data::DatasetKind,
    /// The dataset root.
    pub root: PathBuf,
    /// Where `slr prepare` wrote its index and backgrounds, when not in the root.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prepared: Option<PathBuf>,
    /// The perceptual network's weights, when given (or [`RANDOM_PERCEPTUAL`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perceptual_weights: Option<PathBuf>,
}

impl RunInputs {
    /// The inputs with every path made absolute (relative to the current folder), so that a
    /// run resumes from any folder.
    pub fn absolute(mut self) -> Self {
        let abs = |p: &Path| {
            std::fs::canonicalize(p)
                .or_else(|_| std::path::absolute(p))
                .unwrap_or_else(|_| p.to_path_buf())
        };
        self.root = abs(&self.root);
        self.prepared = self.prepared.as_deref().map(abs);
        self.perceptual_weights = self.perceptual_weights.as_deref().map(|p| {
            if is_random(p) {
                p.to_path_buf()
            } else {
                abs(p)
            }
        });
        self
    }
}

/// What `--perceptual` takes instead of a file for VGG19 with random weights (PyTorch's default
/// initialisation, seeded by the config's seed): the official loss stack's cost without its
/// meaning, for timing and smoke runs only. A file of that name in the current folder wins.
pub const RANDOM_PERCEPTUAL: &str = "random";

/// Whether `path` asks for [`RANDOM_PERCEPTUAL`] weights.
pub fn is_random(path: &Path) -> bool {
    path.as_os_str() == RANDOM_PERCEPTUAL && !path.exists()
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            stage: Stage::Fluid,
            size: 256,
            batch: 16,
            epoch_iters: 500,
            max_epochs: 100,
            lr_g: 5e-4,
            lr_d: 2e-3,
            beta1: 0.0,
            beta2: 0.9,
            epsilon: 1e-8,
            niter: 100,
            niter_decay: 10,
            l1: 1.0,
            perceptual: 10.0,
            perceptual_net: PerceptualNet::Alex,
            gan: true,
            lambda_feat: 10.0,
            epe: 10.0,
            mv: 1.0,
            atv: 0.3,
            adc: 1.0,
            fluid_region: 3.0,
            rock_region: 30.0,
            rock_decay: 20.0,
            rock_target: 0.25,
            gamma_smoothl1: 0.1,
            noise: true,
            balanced: true,
            checkpoint_every: 500,
            holdout: 1,
            validation_batches: 2,
            standing_stats: 0,
            seed: 0,
            workers: 2,
            network: NetworkSizes::default(),
            inputs: None,
        }
    }
}

fn show(v: Option<&toml::Value>) -> String {
    v.map_or_else(|| "unset".into(), ToString::to_string)
}

impl TrainConfig {
    /// Reads a TOML file; unknown keys are errors.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
        // An empty file would train silently with every default (W = 256, batch 16): that is
        // almost always a wrong path or a truncated file, not a choice.
        let table: toml::Table = toml::from_str(&text)
            .map_err(|e| Error::file(path, format!("not a training config: {}", e.message())))?;
        if table.is_empty() {
            return Err(Error::file(
                path,
                "the config sets nothing; copy one of configs/*.toml (the official values) \
                 and change what you need",
            ));
        }
        let c: Self = toml::from_str(&text)
            .map_err(|e| Error::file(path, format!("not a training config: {}", e.message())))?;
        c.check().map_err(|e| Error::file(path, e))?;
        Ok(c)
    }

    /// The config as TOML (what a run directory keeps).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a config serialises")
    }

    /// The keys whose values differ between `self` and `other` (`[inputs]` left aside), in
    /// TOML's names: empty when the two train the same way.
    pub fn differences(&self, other: &Self) -> Vec<String> {
        let table = |c: &Self| -> toml::Table {
            let c = Self {
                inputs: None,
                ..c.clone()
            };
            toml::from_str(&c.to_toml()).expect("a config serialises")
        };
        let (a, b) = (table(self), table(other));
        a.keys()
            .chain(b.keys())
            .filter(|k| a.get(*k) != b.get(*k))
            .map(|k| format!("{k} ({} vs {})", show(a.get(k)), show(b.get(k))))
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect()
    }

    /// Checks the values.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.size == 0 || !self.size.is_multiple_of(4) {
            return Err(format!(
                "size {} must be a positive multiple of 4",
                self.size
            ));
        }
        if self.stage.needs_hints() && !self.size.is_multiple_of(256) {
            return Err(format!(
                "size {}: the motion translator's U-Net halves the input 8 times, so the {} stage needs a multiple of 256",
                self.size,
                self.stage.name()
            ));
        }
        if self.batch == 0 || self.epoch_iters == 0 || self.checkpoint_every == 0 {
            return Err("batch, epoch_iters and checkpoint_every must be positive".into());
        }
        if !(self.lr_g > 0.0 && self.lr_d > 0.0 && self.epsilon > 0.0) {
            return Err("learning rates and epsilon must be positive".into());
        }
        if !(0.0..1.0).contains(&self.beta1) || !(0.0..1.0).contains(&self.beta2) {
            return Err("Adam betas must be in [0, 1)".into());
        }
        Ok(())
    }

    /// The official options stored with the generator's weights (what `slr animate` reads).
    pub fn options(&self) -> serde_json::Value {
        serde_json::json!({ "W": self.size, "stage": self.stage.name(), "bn_noise_misc": !self.noise, "trained_with": "slr" })
    }
}
