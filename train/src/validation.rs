//! Between iterations: the standing pass (batch-norm statistics and spectral-norm vectors
//! brought up to date with the current weights) and the validation on held-out items, with its
//! line of `validation.jsonl` and the sample picture.

use std::path::Path;

use burn::prelude::*;
use model::noise;

use crate::batches::FixedBatches;
use crate::losses::{Perceptual, end_point_error, l1};
use crate::run::Run;
use crate::stage::{Columns, Metric, TrainStage};
use crate::{Result, logs};

fn scalar(t: &Tensor<1>) -> f64 {
    model::tensor_to_vec(t.clone())[0] as f64
}

fn sum_of(t: Tensor<1>) -> f64 {
    model::tensor_to_vec(t).iter().map(|&v| v as f64).sum()
}

impl<S: TrainStage> Run<S> {
    /// The standing pass: training-mode forwards without gradients over fixed training items,
    /// so the stored batch-norm statistics and spectral-norm vectors follow the current weights
    /// (see [`crate::TrainConfig::standing_stats`]). Deterministic: fixed items, reseeded
    /// noise.
    ///
    /// The forwards run through a copy whose parameters track no gradient and which shares
    /// the buffers (Burn's `RunningState` cells) with the trained network: they update them
    /// without recording an autodiff graph. (Burn frees the graph of a forward that no backward
    /// consumes only at the next backward, so a standing pass through the tracked network kept
    /// every batch's activations: ~430 MiB per batch of the joint stage at W = 64, batch 2.)
    pub fn standing(&self, items: &FixedBatches) -> Result<()> {
        if items.batches.is_empty() {
            return Ok(());
        }
        noise::reseed(self.cfg.seed ^ 0x57a7_d1e6, self.cfg.noise);
        let untracked = self.generator.clone().no_grad();
        for b in &items.batches {
            let _ = self.stage.forward(&untracked, b)?;
        }
        Ok(())
    }

    /// The validation loss: the mean L1 (end-point error for motion) of the eval-mode
    /// prediction over the validation items. With `out = (run directory, iteration)`, also its
    /// line of `validation.jsonl` (returned too) with the image metrics of `infer` (PSNR, SSIM,
    /// and LPIPS when the perceptual network is LPIPS AlexNet), and the sample picture of the
    /// first batch.
    pub fn validate(
        &self,
        v: &FixedBatches,
        out: Option<(&Path, usize)>,
    ) -> Result<(f64, Option<serde_json::Value>)> {
        let g = self.generator.valid();
        let metric = self.stage.metric();
        let images = metric == Metric::L1;
        let mut sum = 0.0;
        // The first batch's picture columns: before, prediction, target, after.
        let mut first: Option<(Tensor<4>, Tensor<4>, Columns, Columns)> = None;
        // Sums over the items of PSNR, SSIM and LPIPS, and the item count.
        let mut quality = ([0.0f64; 3], 0usize);
        let lpips = match &self.perceptual {
            Some(Perceptual::Alex(net)) if out.is_some() && images => Some(net.valid()),
            _ => None,
        };
        for b in &v.batches {
            let p = self.stage.forward(&g, b)?;
            let err = match metric {
                Metric::Epe => end_point_error(p.pred.clone(), p.target.clone()),
                Metric::L1 => l1(p.pred.clone(), p.target.clone()),
            };
            sum += scalar(&err);
            if out.is_some() && images {
                let unit = |t: Tensor<4>| ((t + 1.0) * 0.5).clamp(0.0, 1.0);
                let (u, t) = (unit(p.pred.clone()), unit(p.target.clone()));
                quality.0[0] += sum_of(infer::psnr(u.clone(), t.clone()));
                quality.0[1] += sum_of(infer::ssim(u, t));
                if let Some(net) = &lpips {
                    quality.0[2] += sum_of(net.forward(p.pred.clone(), p.target.clone()));
                }
                quality.1 += p.pred.dims()[0];
            }
            if first.is_none() && out.is_some() {
                let (before, after) = self.stage.sample_layers(b, &p);
                first = Some((p.pred, p.target, before, after));
            }
        }
        let loss = sum / v.batches.len().max(1) as f64;
        let Some((dir, iteration)) = out else {
            return Ok((loss, None));
        };
        let mut line = serde_json::json!({ "iteration": iteration, metric.name(): loss });
        let ([psnr, ssim, lpips_sum], items) = quality;
        if items > 0 {
            let n = items as f64;
            line["psnr"] = (psnr / n).into();
            line["ssim"] = (ssim / n).into();
            if lpips.is_some() {
                line["lpips"] = (lpips_sum / n).into();
            }
        }
        logs::append_validation(dir, &line)?;
        if let Some((p, t, before, after)) = first {
            let path = dir.join("samples").join(format!("iter-{iteration:07}.png"));
            match metric {
                Metric::Epe => crate::plot::flow_grid(&path, p, t)?,
                Metric::L1 => {
                    let columns: Columns = before
                        .into_iter()
                        .chain([("prediction", p), ("target", t)])
                        .chain(after)
                        .collect();
                    crate::plot::sample_grid(&path, &columns)?;
                }
            }
        }
        Ok((loss, Some(line)))
    }
}
