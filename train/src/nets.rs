//! The networks a stage trains and how they are built from `--init` checkpoints (or freshly).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use model::{BackgroundNet, Checkpoint, MotionTranslator, RawTensor, SingleLayer, Slr, state_dict};

use crate::collective::GradientSum;
use crate::{Adam, Result, Stage};
use burn::optim::GradientsParams;

/// `$body` with `$m` bound to the network of whichever [`StageGenerator`] `$g` is.
macro_rules! each_net {
    ($g:expr, $m:ident => $body:expr) => {
        match $g {
            StageGenerator::Fluid($m) => $body,
            StageGenerator::Background($m) => $body,
            StageGenerator::Joint($m) => $body,
            StageGenerator::Motion($m) => $body,
        }
    };
}

/// [`each_net!`] whose `$body` makes a network of the same kind, wrapped back in its variant.
macro_rules! map_net {
    ($g:expr, $m:ident => $body:expr) => {
        match $g {
            StageGenerator::Fluid($m) => StageGenerator::Fluid($body),
            StageGenerator::Background($m) => StageGenerator::Background($body),
            StageGenerator::Joint($m) => StageGenerator::Joint($body),
            StageGenerator::Motion($m) => StageGenerator::Motion($body),
        }
    };
}

/// The generator of a stage.
#[derive(Debug, Clone)]
pub enum StageGenerator {
    /// Stage 1: encoder + Z + pconv decoder.
    Fluid(SingleLayer),
    /// Stage 2: the background network.
    Background(BackgroundNet),
    /// Stage 3: SLR.
    Joint(Slr),
    /// The motion translator.
    Motion(MotionTranslator),
}

impl StageGenerator {
    /// Builds the stage's generator from `ckpt` (keys it lacks are an error unless the checkpoint
    /// creates them, see [`Checkpoint::or_fresh`]).
    pub fn load(stage: Stage, ckpt: &Checkpoint, device: &Device) -> model::Result<Self> {
        Ok(match stage {
            Stage::Fluid | Stage::Finetune => {
                // Training always clamps Z' to [-20, 20] (the official default).
                let mut s = SingleLayer::load(ckpt, device)?;
                s.clamp_z = true;
                Self::Fluid(s)
            }
            Stage::Background => Self::Background(BackgroundNet::load(ckpt, device)?),
            Stage::Joint => Self::Joint(Slr::load(ckpt, device)?),
            Stage::Motion => Self::Motion(MotionTranslator::load(ckpt, device)?),
        })
    }

    /// The official-key tensors (after `valid()`: running statistics up to date).
    pub fn state_dict(&self, keys: &[String]) -> BTreeMap<String, RawTensor> {
        each_net!(self, m => state_dict(m, keys))
    }

    /// One optimiser step on the generator's parameters.
    pub fn step(self, adam: &mut Adam, grads: &GradientsParams, lr: f64) -> Self {
        map_net!(self, m => adam.step(m, grads, lr))
    }

    /// The eval-mode copy on the plain device.
    pub fn valid(&self) -> Self {
        map_net!(self, m => m.valid())
    }

    /// A training-mode copy whose parameters track no gradient, sharing the buffers (running
    /// statistics, spectral-norm vectors: Burn's `RunningState` cells) with `self`: a forward
    /// through it updates them without recording an autodiff graph. (Burn frees the graph of a
    /// forward that no backward consumes only at the next backward, so the standing pass through
    /// the tracked network kept every batch's activations: ~430 MiB per batch of the joint stage
    /// at W = 64, batch 2.)
    pub fn untracked(&self) -> Self {
        map_net!(self, m => m.clone().no_grad())
    }

    /// The gradients of this generator's parameters in `grads`.
    pub fn gradients(&self, grads: burn::tensor::Gradients) -> GradientsParams {
        each_net!(self, m => GradientsParams::from_grads(grads, m))
    }

    /// A data-parallel replica on `device`: the same parameters (same ids) and buffers,
    /// sharing no state with `self` (see [`replica`]).
    pub fn replica(&self, device: &Device) -> Self {
        map_net!(self, m => replica(m, device))
    }

    /// The shards' gradients summed on the main device ([`GradientSum`]).
    pub fn all_reduce(&self, grads: Vec<GradientsParams>, sum: &GradientSum) -> GradientsParams {
        each_net!(self, m => sum.sum(m, grads))
    }
}

/// A copy of a training module on the autodiff `device` whose buffers (running statistics,
/// spectral-norm vectors) are fresh cells: Burn's `RunningState` clones share one cell (and
/// average the updates of every thread that writes it), so a replica updated on another thread
/// must not be a plain clone. Parameters keep their ids, so the replica's gradients line up
/// with the original's.
pub fn replica<M: Module>(module: &M, device: &Device) -> M {
    module.valid().train().fork(device)
}

/// The `--init` files (a run directory stands for its generator file) opened and merged (see
/// `merge`).
pub fn merge_checkpoints(paths: &[PathBuf]) -> Result<Checkpoint> {
    let opened = paths
        .iter()
        .map(|p| {
            let p = crate::run_dir::init_file(p)?;
            Ok((Checkpoint::open(&p)?, p))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(merge(opened))
}

/// The opened `--init` checkpoints as one (a later file's key wins; the first options found),
/// named after their files.
pub(crate) fn merge(opened: Vec<(Checkpoint, PathBuf)>) -> Checkpoint {
    let mut tensors = BTreeMap::new();
    let mut options = None;
    for (c, _) in &opened {
        if options.is_none() {
            options = c.options().cloned();
        }
        // Everything is kept: the generator takes its keys, the discriminator its `netD.*`
        // and a VGG19 perceptual network its `loss_function.*`.
        for (k, t) in c.tensors() {
            tensors.insert(k.clone(), t.clone());
        }
    }
    let name = opened
        .iter()
        .map(|(_, p)| p.display().to_string())
        .collect::<Vec<_>>()
        .join(" + ");
    Checkpoint::from_tensors(Path::new(&name), tensors, options)
}
