//! The networks a stage trains and how they are built from `--init` checkpoints (or freshly).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use model::{BackgroundNet, Checkpoint, MotionTranslator, RawTensor, SingleLayer, Slr, state_dict};

use crate::{Adam, Result, Stage};
use burn::optim::GradientsParams;

/// The generator of a stage.
#[derive(Debug, Clone)]
pub enum Generator {
    /// Stage 1: encoder + Z + pconv decoder.
    Fluid(SingleLayer),
    /// Stage 2: the background network.
    Background(BackgroundNet),
    /// Stage 3: SLR.
    Joint(Slr),
    /// The motion translator.
    Motion(MotionTranslator),
}

impl Generator {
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
        match self {
            Self::Fluid(m) => state_dict(m, keys),
            Self::Background(m) => state_dict(m, keys),
            Self::Joint(m) => state_dict(m, keys),
            Self::Motion(m) => state_dict(m, keys),
        }
    }

    /// One optimiser step on the generator's parameters.
    pub fn step(self, adam: &mut Adam, grads: &GradientsParams, lr: f64) -> Self {
        match self {
            Self::Fluid(m) => Self::Fluid(adam.step(m, grads, lr)),
            Self::Background(m) => Self::Background(adam.step(m, grads, lr)),
            Self::Joint(m) => Self::Joint(adam.step(m, grads, lr)),
            Self::Motion(m) => Self::Motion(adam.step(m, grads, lr)),
        }
    }

    /// The eval-mode copy on the plain device.
    pub fn valid(&self) -> Self {
        match self {
            Self::Fluid(m) => Self::Fluid(m.valid()),
            Self::Background(m) => Self::Background(m.valid()),
            Self::Joint(m) => Self::Joint(m.valid()),
            Self::Motion(m) => Self::Motion(m.valid()),
        }
    }

    /// The gradients of this generator's parameters in `grads`.
    pub fn gradients(&self, grads: burn::tensor::Gradients) -> GradientsParams {
        match self {
            Self::Fluid(m) => GradientsParams::from_grads(grads, m),
            Self::Background(m) => GradientsParams::from_grads(grads, m),
            Self::Joint(m) => GradientsParams::from_grads(grads, m),
            Self::Motion(m) => GradientsParams::from_grads(grads, m),
        }
    }

    /// A data-parallel replica on `device`: the same parameters (same ids) and buffers,
    /// sharing no state with `self` (see [`replica`]).
    pub fn replica(&self, device: &Device) -> Self {
        match self {
            Self::Fluid(m) => Self::Fluid(replica(m, device)),
            Self::Background(m) => Self::Background(replica(m, device)),
            Self::Joint(m) => Self::Joint(replica(m, device)),
            Self::Motion(m) => Self::Motion(replica(m, device)),
        }
    }

    /// The shards' gradients summed on `device` ([`crate::trainer::all_reduce`]).
    pub fn all_reduce(&self, grads: Vec<GradientsParams>, device: &Device) -> GradientsParams {
        use crate::trainer::all_reduce;
        match self {
            Self::Fluid(m) => all_reduce(m, grads, device),
            Self::Background(m) => all_reduce(m, grads, device),
            Self::Joint(m) => all_reduce(m, grads, device),
            Self::Motion(m) => all_reduce(m, grads, device),
        }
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

/// The tensors of several checkpoints merged (later files override earlier ones), options from
/// the first that has them.
pub fn merge_checkpoints(paths: &[PathBuf]) -> Result<Checkpoint> {
    let mut tensors = BTreeMap::new();
    let mut options = None;
    for p in paths {
        let c = Checkpoint::open(&crate::run_dir::init_file(p)?)?;
        if options.is_none() {
            options = c.options().cloned();
        }
        // Everything is kept: the generator takes its keys, the discriminator its `netD.*`
        // and a VGG19 perceptual network its `loss_function.*`.
        for (k, t) in c.tensors() {
            tensors.insert(k.clone(), t.clone());
        }
    }
    let name = paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(" + ");
    Ok(Checkpoint::from_tensors(Path::new(&name), tensors, options))
}
