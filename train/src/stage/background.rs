//! Stage 2: the background network against each clip's averaged frame, with L1 + perceptual
//! (no GAN, as the official stage 2).

use burn::prelude::*;
use model::{BackgroundNet, Checkpoint, SlrConfig};

use super::{Losses, Prediction, Term, TrainStage};
use crate::loader::Batch;
use crate::{NetworkSizes, Result};

/// Stage 2 (`--stage background`).
pub(crate) struct Background;

impl TrainStage for Background {
    type Net = BackgroundNet;
    type Extra = ();

    fn load(
        &self,
        ckpt: &Checkpoint,
        sizes: &NetworkSizes,
        device: &Device,
    ) -> model::Result<BackgroundNet> {
        // The widths of the checkpoint's SLR (the official ones for a fresh run), `sizes` over.
        let config = sizes.slr(SlrConfig::from_checkpoint(ckpt)?);
        BackgroundNet::load(ckpt, &config.background_channels(), device)
    }

    fn forward(&self, net: &BackgroundNet, batch: &Batch) -> Result<Prediction<()>> {
        Ok(Prediction {
            pred: net.background(batch.frames[0].clone()),
            target: batch.background.clone(),
            extra: (),
        })
    }

    fn loss_terms(&self, losses: &Losses, _batch: &Batch, p: &Prediction<()>) -> Vec<Term> {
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

    fn discriminator_channels(&self) -> Option<usize> {
        None
    }
}
