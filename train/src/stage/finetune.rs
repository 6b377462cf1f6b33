//! The finetune stage: the fluid branch trained on the motion a frozen, trained motion
//! translator predicts from the item's online hints (instead of the clip's motion), so the
//! renderer learns the translator's mistakes.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use model::{Checkpoint, MotionTranslator, SingleLayer, tensor_to_vec};

use super::fluid::{load_single_layer, single_layer_terms};
use super::inputs::{motion_input, triplet_with};
use super::{Losses, Prediction, Term, TrainStage};
use crate::loader::Batch;
use crate::{Error, NetworkSizes, Result, run_dir};

/// Where a finetune run keeps its frozen motion translator.
pub(crate) const MOTION_FILE: &str = "motion.safetensors";

/// The motion translator's keys.
const MOTION_PREFIX: &str = "motion_predictor.";

/// The finetune stage (`--stage finetune`), with its frozen motion translator (eval mode, on
/// the main plain device).
pub(crate) struct Finetune {
    motion: MotionTranslator,
}

impl Finetune {
    /// The stage of a new run: the motion translator from the first `--init` file that has
    /// one (written into the run directory `out`, so a resume needs no `--init`), and the
    /// other `--init` files, opened, for the fluid branch.
    pub fn from_init(
        init: &[PathBuf],
        out: &Path,
        device: &Device,
    ) -> Result<(Self, Vec<(Checkpoint, PathBuf)>)> {
        let mut motion = None;
        let mut rest = Vec::new();
        for p in init {
            let p = run_dir::init_file(p)?;
            let c = Checkpoint::open(&p)?;
            if motion.is_none() && c.keys().any(|k| k.starts_with(MOTION_PREFIX)) {
                motion = Some(c);
            } else {
                rest.push((c, p));
            }
        }
        let Some(c) = motion else {
            return Err(Error::NoMotionTranslator);
        };
        let plain = device.clone().inner();
        let net = MotionTranslator::load(&c, &plain)?;
        let keys: Vec<String> = c
            .used_keys()
            .into_iter()
            .filter(|k| k.starts_with(MOTION_PREFIX))
            .collect();
        let file = out.join(MOTION_FILE);
        Checkpoint::from_tensors(&file, model::state_dict(&net, &keys), c.options().cloned())
            .save_safetensors(&file, |_| true, &[])?;
        Ok((Self { motion: net }, rest))
    }

    /// The stage of a resumed run: the motion translator its run directory `out` keeps.
    pub fn from_run(out: &Path, device: &Device) -> Result<Self> {
        let path = out.join(MOTION_FILE);
        let plain = device.clone().inner();
        Ok(Self {
            motion: MotionTranslator::load(&Checkpoint::open(&path)?, &plain)?,
        })
    }
}

impl TrainStage for Finetune {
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
        // The translator stays on the main plain device (a shard may be elsewhere).
        let input = motion_input(batch).inner();
        let input = match self.motion.devices().first() {
            Some(d) => input.to_device(d),
            None => input,
        };
        let flow = self.motion.forward(input)?;
        let x = triplet_with(batch, tensor_to_vec(flow))?;
        Ok(Prediction {
            pred: net.forward_train(&x)?,
            target: batch.frames[1].clone(),
            extra: (),
        })
    }

    fn loss_terms(&self, losses: &Losses, _batch: &Batch, p: &Prediction<()>) -> Vec<Term> {
        single_layer_terms(losses, p)
    }
}
