//! The motion translator (SPADE U-Net): `[I_0, moving mask, online hints] -> M` against the
//! clip's motion, with `epe` x end-point error + hinge GAN on flows (a 2-channel
//! discriminator) + feature matching.

use burn::prelude::*;
use model::{Checkpoint, MotionTranslator, MotionTranslatorConfig};

use super::inputs::motion_input;
use super::{Columns, Losses, Metric, Prediction, Term, TrainStage};
use crate::loader::Batch;
use crate::losses::end_point_error;
use crate::{NetworkSizes, Result};

/// The motion stage (`--stage motion`).
pub(crate) struct Motion;

impl TrainStage for Motion {
    type Net = MotionTranslator;
    type Extra = ();

    fn load(
        &self,
        ckpt: &Checkpoint,
        sizes: &NetworkSizes,
        device: &Device,
    ) -> model::Result<MotionTranslator> {
        sizes
            .translator(MotionTranslatorConfig::from_checkpoint(ckpt))
            .load_weights(ckpt, device)
    }

    fn forward(&self, net: &MotionTranslator, batch: &Batch) -> Result<Prediction<()>> {
        Ok(Prediction {
            pred: net.forward(motion_input(batch))?,
            target: batch.flow.clone(),
            extra: (),
        })
    }

    fn loss_terms(&self, losses: &Losses, _batch: &Batch, p: &Prediction<()>) -> Vec<Term> {
        vec![(
            "epe",
            end_point_error(p.pred.clone(), p.target.clone()) * losses.cfg.epe,
        )]
    }

    fn metric(&self) -> Metric {
        Metric::Epe
    }

    fn discriminator_channels(&self) -> Option<usize> {
        Some(2)
    }

    fn sample_layers(&self, _batch: &Batch, _p: &Prediction<()>) -> (Columns, Columns) {
        (Vec::new(), Vec::new())
    }
}
