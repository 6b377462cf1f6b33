//! One training iteration: each shard's forward, losses and backward (on its own thread in a
//! data-parallel run), the gradients summed on the main device, and the two optimiser steps.

use std::collections::BTreeMap;
use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::prelude::*;
use model::{
    Discriminator, feature_matching_loss, hinge_discriminator_loss, hinge_generator_loss, noise,
    tensor_to_vec,
};

use crate::loader::Batch;
use crate::run::Run;
use crate::stage::{Losses, TrainStage};
use crate::{Error, Result};

/// The noise seed of iteration `it` (a resumed run draws the same noise).
fn noise_seed(seed: u64, it: usize) -> u64 {
    (seed ^ 0x9e37_79b9_7f4a_7c15)
        .wrapping_mul(0x0100_0000_01b3)
        .wrapping_add(it as u64)
}

/// The noise seed of shard `i` of a data-parallel step (shard 0 draws what a one-device run
/// draws).
fn replica_seed(seed: u64, i: usize) -> u64 {
    if i == 0 {
        seed
    } else {
        seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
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

/// What one device's shard of a step runs with.
struct Shard<'a, S: TrainStage> {
    stage: &'a S,
    generator: &'a S::Net,
    discriminator: Option<&'a Discriminator>,
    losses: Losses<'a>,
}

/// What one shard of a step gives: the loss values and the gradients of the generator and of
/// the discriminator (of the losses divided by the number of shards).
struct ShardGrads {
    values: BTreeMap<String, f32>,
    generator: GradientsParams,
    discriminator: Option<GradientsParams>,
}

fn scalar(t: &Tensor<1>) -> f32 {
    tensor_to_vec(t.clone())[0]
}

impl<S: TrainStage> Shard<'_, S> {
    /// The forward and loss terms (stopping at a non-finite one), the generator's gradients,
    /// and the discriminator's from the same (pre-update) discriminator on the detached
    /// prediction. Each loss is divided by `parts` before backpropagation, so the shards'
    /// gradients sum to those of the whole batch's mean loss.
    fn run(&self, batch: &Batch, iteration: usize, parts: usize, seed: u64) -> Result<ShardGrads> {
        noise::reseed(seed, self.losses.cfg.noise);
        let clock = Instant::now();
        let p = self.stage.forward(self.generator, batch)?;
        let forward_s = clock.elapsed().as_secs_f64();
        let mut terms = self.stage.loss_terms(&self.losses, batch, &p);
        if let Some(d) = self.discriminator {
            // The generator's terms through a copy of the discriminator whose parameters are
            // constants: its backward stops at the prediction (no discriminator weight
            // gradients, which the generator's optimiser would drop) and the real pass records
            // no graph. Like the official step, one `discriminate` here and one in the
            // discriminator's step (one power iteration each).
            let frozen = d.clone().no_grad();
            let (fake, real) = frozen.discriminate(p.pred.clone(), p.target.clone());
            terms.push(("gan", hinge_generator_loss(&fake)));
            terms.push((
                "gan_feat",
                feature_matching_loss(&fake, &real, self.losses.cfg.lambda_feat),
            ));
        }
        let mut values = BTreeMap::new();
        let finite = |term: &str, v: f32| {
            if v.is_finite() {
                Ok(v)
            } else {
                Err(Error::NonFinite {
                    iteration,
                    term: term.into(),
                    value: v,
                })
            }
        };
        for (name, t) in &terms {
            values.insert((*name).to_string(), finite(name, scalar(t))?);
        }
        let total = terms
            .into_iter()
            .map(|(_, t)| t)
            .reduce(|a, b| a + b)
            .ok_or(Error::NoLossTerm)?;
        values.insert("total".into(), scalar(&total));
        let share = |loss: Tensor<1>| {
            if parts > 1 { loss / parts as f32 } else { loss }
        };
        let losses_s = clock.elapsed().as_secs_f64() - forward_s;
        let generator = GradientsParams::from_grads(share(total).backward(), self.generator);
        let backward_s = clock.elapsed().as_secs_f64() - forward_s - losses_s;
        let discriminator = match self.discriminator {
            Some(d) => {
                let (fake, real) = d.discriminate(p.pred.detach(), p.target);
                let loss_d = hinge_discriminator_loss(&fake, &real);
                values.insert(
                    "discriminator".into(),
                    finite("discriminator", scalar(&loss_d))?,
                );
                Some(GradientsParams::from_grads(share(loss_d).backward(), d))
            }
            None => None,
        };
        tracing::debug!(
            "iteration {iteration}: forward {forward_s:.2} s, losses {losses_s:.2} s, backward \
             {backward_s:.2} s, discriminator step {:.2} s",
            clock.elapsed().as_secs_f64() - forward_s - losses_s - backward_s
        );
        Ok(ShardGrads {
            values,
            generator,
            discriminator,
        })
    }
}

impl<S: TrainStage> Run<S> {
    /// The main device's shard context.
    fn main_shard(&self) -> Shard<'_, S> {
        Shard {
            stage: &self.stage,
            generator: &self.generator,
            discriminator: self.discriminator.as_ref(),
            losses: self.losses(),
        }
    }

    /// One iteration; returns the loss values by name (means over the shards of a
    /// data-parallel step).
    pub fn step(&mut self, batch: &Batch, iteration: usize) -> Result<BTreeMap<String, f32>> {
        let seed = noise_seed(self.cfg.seed, iteration);
        let ShardGrads {
            values,
            generator,
            discriminator,
        } = if self.replicas.is_empty() {
            self.main_shard().run(batch, iteration, 1, seed)?
        } else {
            self.parallel_step(batch, iteration, seed)?
        };
        let clock = Instant::now();
        self.generator = self
            .adam_g
            .step(self.generator.clone(), &generator, self.state.lr_g);
        self.state.adam_g_step = self.adam_g.step;
        if let (Some(d), Some(grads)) = (self.discriminator.take(), discriminator) {
            self.discriminator = Some(self.adam_d.step(d, &grads, self.state.lr_d));
            self.state.adam_d_step = self.adam_d.step;
        }
        tracing::debug!(
            "iteration {iteration}: optimiser steps {:.2} s",
            clock.elapsed().as_secs_f64()
        );
        Ok(values)
    }

    /// The shards of `batch` through the main device and every replica at once (one thread
    /// each); the gradients all-reduced (summed in device order) on the main device.
    fn parallel_step(&self, batch: &Batch, iteration: usize, seed: u64) -> Result<ShardGrads> {
        let devices: Vec<Device> = std::iter::once(self.device.clone())
            .chain(self.replicas.iter().map(|r| r.device.clone()))
            .collect();
        let parts = devices.len();
        let shards = batch.shards(&devices).ok_or_else(|| {
            Error::Usage(format!(
                "a batch of {} does not split over {parts} devices",
                batch.len()
            ))
        })?;
        // This step's replicas: the current weights and buffers, in cells of their own.
        let generators: Vec<S::Net> = self
            .replicas
            .iter()
            .map(|r| replica(&self.generator, &r.device))
            .collect();
        let discriminators: Vec<Option<Discriminator>> = self
            .replicas
            .iter()
            .map(|r| self.discriminator.as_ref().map(|d| replica(d, &r.device)))
            .collect();
        let results: Vec<Result<ShardGrads>> = std::thread::scope(|scope| {
            let workers: Vec<_> = (1..parts)
                .map(|i| {
                    let shard = Shard {
                        generator: &generators[i - 1],
                        discriminator: discriminators[i - 1].as_ref(),
                        losses: Losses {
                            perceptual: self.replicas[i - 1].perceptual.as_ref(),
                            ..self.losses()
                        },
                        ..self.main_shard()
                    };
                    let batch = &shards[i];
                    let seed = replica_seed(seed, i);
                    scope.spawn(move || shard.run(batch, iteration, parts, seed))
                })
                .collect();
            let first = self.main_shard().run(&shards[0], iteration, parts, seed);
            std::iter::once(first)
                .chain(
                    workers
                        .into_iter()
                        .map(|w| w.join().unwrap_or(Err(Error::WorkerPanicked { iteration }))),
                )
                .collect()
        });
        let mut values = BTreeMap::new();
        let mut grads_g = Vec::with_capacity(parts);
        let mut grads_d = Vec::with_capacity(parts);
        for r in results {
            let r = r?;
            for (k, v) in r.values {
                *values.entry(k).or_insert(0.0) += v / parts as f32;
            }
            grads_g.push(r.generator);
            grads_d.extend(r.discriminator);
        }
        Ok(ShardGrads {
            values,
            generator: self.gradient_sum.sum(&self.generator, grads_g),
            discriminator: self
                .discriminator
                .as_ref()
                .map(|d| self.gradient_sum.sum(d, grads_d)),
        })
    }
}
