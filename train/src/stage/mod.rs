//! The stages a run can train, each behind [`TrainStage`]: what the stage's network is and how
//! it is built, what it predicts from a batch and against which target, its loss terms, and
//! how it is validated. The training loop ([`crate::train`]) is written once over this trait;
//! a new stage is one file here and one arm in `trainer::train_stage`.

mod background;
mod finetune;
mod fluid;
mod inputs;
mod joint;
mod motion;

use burn::module::Module;
use burn::prelude::*;
use model::Checkpoint;

use crate::Result;
use crate::loader::Batch;
use crate::losses::{Perceptual, l1};
use crate::{NetworkSizes, TrainConfig};

pub(crate) use background::Background;
pub(crate) use finetune::{Finetune, MOTION_FILE};
pub(crate) use fluid::Fluid;
pub(crate) use joint::Joint;
pub(crate) use motion::Motion;

/// Columns of the sample picture: `(name, [B, C, W, W] in [-1, 1])`.
pub(crate) type Columns = Vec<(&'static str, Tensor<4>)>;

/// A named, weighted loss term (a scalar tensor).
pub(crate) type Term = (&'static str, Tensor<1>);

/// What a stage's training-mode forward gives.
pub(crate) struct Prediction<X> {
    /// The output compared with `target`, `[B, C, W, W]`: images in [-1, 1] (C = 3) or a
    /// motion field in pixels per frame (C = 2). The discriminator's fake input.
    pub pred: Tensor<4>,
    /// What `pred` should be (the discriminator's real input).
    pub target: Tensor<4>,
    /// Whatever else the stage's losses or sample picture need.
    pub extra: X,
}

/// How a stage's validation compares prediction and target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Metric {
    /// Images: mean L1, plus PSNR, SSIM (and LPIPS) in `validation.jsonl`, a picture grid.
    L1,
    /// Motion fields: the end-point error, a flow picture grid.
    Epe,
}

impl Metric {
    /// Its key in `validation.jsonl`.
    pub fn name(self) -> &'static str {
        match self {
            Self::L1 => "l1",
            Self::Epe => "epe",
        }
    }
}

/// One stage of the official training.
pub(crate) trait TrainStage: Sync {
    /// The network the stage trains (the generator).
    type Net: Module + Clone + Send + Sync;
    /// What [`TrainStage::forward`] gives besides prediction and target.
    type Extra;

    /// Builds the network from `ckpt` (on the autodiff training device, or the plain one for
    /// evaluation): the sizes `ckpt` shows, those of `sizes` over them.
    fn load(
        &self,
        ckpt: &Checkpoint,
        sizes: &NetworkSizes,
        device: &Device,
    ) -> model::Result<Self::Net>;

    /// The training-mode forward of `batch` through `net`.
    fn forward(&self, net: &Self::Net, batch: &Batch) -> Result<Prediction<Self::Extra>>;

    /// The stage's weighted loss terms (the GAN terms, which every stage with a discriminator
    /// shares, are added by the step).
    fn loss_terms(&self, losses: &Losses, batch: &Batch, p: &Prediction<Self::Extra>) -> Vec<Term>;

    /// The validation metric.
    fn metric(&self) -> Metric {
        Metric::L1
    }

    /// The discriminator's input channels, or `None` when the stage trains without one
    /// (whatever the config's `gan`).
    fn discriminator_channels(&self) -> Option<usize> {
        Some(3)
    }

    /// The sample picture's columns before prediction and target, then after them:
    /// `(name, [B, C, W, W] in [-1, 1])`. Default: the input frame first, nothing after.
    fn sample_layers(&self, batch: &Batch, _p: &Prediction<Self::Extra>) -> (Columns, Columns) {
        (vec![("input", batch.frames[0].clone())], Vec::new())
    }
}

/// What the loss terms are weighted by and computed with: the config, the current region
/// weights (the joint stage's, decayed per epoch) and the frozen perceptual network.
pub(crate) struct Losses<'a> {
    /// The run's config (weights of every term).
    pub cfg: &'a TrainConfig,
    /// `(fluid_region, rock_region)` weights at this epoch.
    pub region_weights: (f32, f32),
    /// The perceptual network, when the config has one.
    pub perceptual: Option<&'a Perceptual>,
}

impl Losses<'_> {
    /// `l1 x L1 + perceptual x P` of an image prediction, scaled by `weight`, as the terms
    /// `names = [l1 name, perceptual name]`.
    pub fn image_terms(
        &self,
        pred: Tensor<4>,
        target: Tensor<4>,
        names: [&'static str; 2],
        weight: f32,
        terms: &mut Vec<Term>,
    ) {
        terms.push((
            names[0],
            l1(pred.clone(), target.clone()) * (self.cfg.l1 * weight),
        ));
        if let (Some(p), true) = (self.perceptual, self.cfg.perceptual > 0.0) {
            terms.push((
                names[1],
                p.distance(pred, target) * (self.cfg.perceptual * weight),
            ));
        }
    }
}
