//! Stage 1: the fluid branch (encoder + Z + partial-convolution decoder, the single-layer
//! network) against the middle frame, with L1 + perceptual + GAN.

use burn::prelude::*;
use model::{Checkpoint, SingleLayer, SingleLayerConfig};

use super::inputs::triplet;
use super::{Losses, Prediction, Term, TrainStage};
use crate::loader::Batch;
use crate::{NetworkSizes, Result};

/// Stage 1 (`--stage fluid`).
pub(crate) struct Fluid;

/// The single-layer network as training builds it: the sizes of `ckpt` with `sizes` over them,
/// Z' clamped to [-20, 20] (the official default), for stage 1 and the finetune stage alike.
pub(super) fn load_single_layer(
    ckpt: &Checkpoint,
    sizes: &NetworkSizes,
    device: &Device,
) -> model::Result<SingleLayer> {
    let mut config = SingleLayerConfig::from_checkpoint(ckpt)?;
    config.widths = sizes.slr(config.widths);
    config.clamp_z = true;
    config.load_weights(ckpt, device)
}

/// The single layer's terms: L1 + perceptual of the prediction against the middle frame.
pub(super) fn single_layer_terms(losses: &Losses, p: &Prediction<()>) -> Vec<Term> {
    let mut terms = Vec::new();
    losses.image_terms(
        p.pred.clone(),
        p.target.clone(),
        ["l1", "perceptual"],
        1.0,
        &mut terms,
    );
    terms
}

impl TrainStage for Fluid {
    type Net = SingleLayer;
    type Extra = ();

    fn load(
        &self,
        ckpt: &Checkpoint,
        sizes: &NetworkSizes,
        device: &Device,
    ) -> model::Result<SingleLayer> {
        load_single_layer(ckpt, sizes, device)
    }

    fn forward(&self, net: &SingleLayer, batch: &Batch) -> Result<Prediction<()>> {
        Ok(Prediction {
            pred: net.forward_train(&triplet(batch)?)?,
            target: batch.frames[1].clone(),
            extra: (),
        })
    }

    fn loss_terms(&self, losses: &Losses, _batch: &Batch, p: &Prediction<()>) -> Vec<Term> {
        single_layer_terms(losses, p)
    }
}
