//! Stage 3: SLR jointly, with the alpha encoder and refiner, against the middle frame and the
//! averaged background, with the alpha terms (total variation, consistency, and the region
//! terms from the alpha labels).

use burn::prelude::*;
use model::{Checkpoint, Slr, SlrConfig, SlrTrainOutput};

use super::inputs::{label_masks, triplet};
use super::{Columns, Losses, Prediction, Term, TrainStage};
use crate::loader::Batch;
use crate::losses::{smooth_l1, total_variation};
use crate::{NetworkSizes, Result};

/// Stage 3 (`--stage joint`).
pub(crate) struct Joint;

impl TrainStage for Joint {
    type Net = Slr;
    type Extra = SlrTrainOutput;

    fn load(&self, ckpt: &Checkpoint, sizes: &NetworkSizes, device: &Device) -> model::Result<Slr> {
        sizes
            .slr(SlrConfig::from_checkpoint(ckpt)?)
            .load_weights(ckpt, device)
    }

    fn forward(&self, net: &Slr, batch: &Batch) -> Result<Prediction<SlrTrainOutput>> {
        let out = net.forward_train(&triplet(batch)?)?;
        Ok(Prediction {
            pred: out.image.clone(),
            target: batch.frames[1].clone(),
            extra: out,
        })
    }

    fn loss_terms(
        &self,
        losses: &Losses,
        batch: &Batch,
        p: &Prediction<SlrTrainOutput>,
    ) -> Vec<Term> {
        let c = losses.cfg;
        let out = &p.extra;
        let mut terms = Vec::new();
        losses.image_terms(
            p.pred.clone(),
            p.target.clone(),
            ["l1", "perceptual"],
            1.0,
            &mut terms,
        );
        if c.mv > 0.0 {
            losses.image_terms(
                out.background.clone(),
                batch.background.clone(),
                ["l1_bg", "perceptual_bg"],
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
        let (fluid_w, rock_w) = losses.region_weights;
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
        terms
    }

    /// Input first; the layers (background, fluid, refined alpha) after the target.
    fn sample_layers(&self, batch: &Batch, p: &Prediction<SlrTrainOutput>) -> (Columns, Columns) {
        let o = &p.extra;
        let alpha = burn::tensor::activation::sigmoid(o.refined_alpha_logit.clone());
        (
            vec![("input", batch.frames[0].clone())],
            vec![
                ("background", o.background.clone()),
                ("fluid", o.fluid.clone()),
                ("alpha", alpha.repeat_dim(1, 3) * 2.0 - 1.0),
            ],
        )
    }
}
