//! Everything that changes during a run of one stage: its networks, optimisers and state, and
//! what it does between iterations (the per-epoch schedules, checkpoints). Built by
//! `setup.rs`, stepped by `step.rs`, validated by `validation.rs`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use model::Discriminator;

use crate::collective::GradientSum;
use crate::losses::Perceptual;
use crate::run_dir::{self, TrainState};
use crate::stage::{Losses, TrainStage};
use crate::{Adam, Result, Stage, TrainConfig};

/// A run of stage `S`.
pub(crate) struct Run<S: TrainStage> {
    /// The stage (and what it keeps frozen).
    pub stage: S,
    pub cfg: TrainConfig,
    /// The network trained (on the main autodiff device).
    pub generator: S::Net,
    /// The checkpoint keys of `generator`, in the order it read them.
    pub keys_g: Vec<String>,
    pub discriminator: Option<Discriminator>,
    pub keys_d: Vec<String>,
    pub adam_g: Adam,
    pub adam_d: Adam,
    /// What a checkpoint stores besides the networks.
    pub state: TrainState,
    pub perceptual: Option<Perceptual>,
    /// The main (autodiff) device.
    pub device: Device,
    /// The other devices of a data-parallel run.
    pub replicas: Vec<Replica>,
    /// How a data-parallel step sums its shards' gradients.
    pub gradient_sum: GradientSum,
}

/// A device of a data-parallel run besides the main one, with its copy of the frozen
/// perceptual network.
pub(crate) struct Replica {
    pub device: Device,
    pub perceptual: Option<Perceptual>,
}

impl<S: TrainStage> Run<S> {
    /// The loss context of the main device.
    pub fn losses(&self) -> Losses<'_> {
        Losses {
            cfg: &self.cfg,
            region_weights: self.state.region_weights,
            perceptual: self.perceptual.as_ref(),
        }
    }

    /// Makes this a data-parallel run over the main device and `replicas` (none: one device).
    pub fn spread_over(&mut self, replicas: &[Device]) {
        self.replicas = replicas
            .iter()
            .map(|d| Replica {
                device: d.clone(),
                perceptual: self.perceptual.clone().map(|p| p.fork(d)),
            })
            .collect();
        if !replicas.is_empty() {
            let devices: Vec<Device> = std::iter::once(self.device.clone())
                .chain(replicas.iter().cloned())
                .collect();
            self.gradient_sum = GradientSum::for_devices(&devices);
        }
    }

    /// The official per-epoch schedules: learning rates decay every `niter` epochs by
    /// `1 - 1/niter_decay`; the joint stage's region weights by `1 - 1/rock_decay`.
    pub fn end_of_epoch(&mut self, epoch: usize) {
        let c = &self.cfg;
        if c.niter > 0 && c.niter_decay > 0 && epoch.is_multiple_of(c.niter) {
            let k = 1.0 - 1.0 / c.niter_decay as f64;
            self.state.lr_g *= k;
            self.state.lr_d *= k;
        }
        if c.stage == Stage::Joint && c.rock_decay > 0.0 {
            let k = 1.0 - 1.0 / c.rock_decay;
            self.state.region_weights = (
                self.state.region_weights.0 * k,
                self.state.region_weights.1 * k,
            );
        }
    }

    /// A checkpoint of the run in `out` (see [`run_dir::save`]); its folder.
    pub fn save(&self, out: &Path) -> Result<PathBuf> {
        let mut optimizer = BTreeMap::new();
        for (k, t) in self.adam_g.state(&self.keys_g) {
            optimizer.insert(format!("g.{k}"), t);
        }
        for (k, t) in self.adam_d.state(&self.keys_d) {
            optimizer.insert(format!("d.{k}"), t);
        }
        let disc = self
            .discriminator
            .as_ref()
            .map(|d| model::state_dict(d, &self.keys_d))
            .unwrap_or_default();
        run_dir::save(
            out,
            model::state_dict(&self.generator, &self.keys_g),
            self.cfg.options(),
            disc,
            optimizer,
            &self.state,
        )
    }
}
