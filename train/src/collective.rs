//! The all-reduce of a data-parallel step: the shards' gradients summed into one set on the
//! main device.
//!
//! Two ways, one result (the sum over shards, in shard order):
//! - **Burn's collectives** ([`burn::tensor::distributed`]) for a group of CUDA GPUs: every
//!   parameter's gradients go through `all_reduce` (NCCL on CUDA), as Burn's own DDP training
//!   synchronises its replicas. Burn 0.22 implements collectives for its CubeCL CUDA runtime
//!   only (flex has none; CubeCL's wgpu runtime answers "no device transport").
//! - **A gather** for every other group (the CPU's shards, wgpu GPUs): each shard's gradients
//!   moved to the main device and added there (Burn's [`GradientsAccumulator`]).

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;
use burn::tensor::distributed::{
    CollectiveTensor, DistributedConfig, DistributedContext, ReduceOperation,
    all_reduce as burn_all_reduce,
};

/// How a data-parallel run sums its shards' gradients.
pub enum GradientSum {
    /// Moved to this (plain) device and added there.
    Gather(Device),
    /// Burn's collective all-reduce over these (plain) devices, main device first; the
    /// communication server lives as long as this value.
    Collective {
        /// The group, in shard order.
        devices: Vec<Device>,
        /// Burn's communication server for the group.
        _context: DistributedContext,
    },
}

impl GradientSum {
    /// The sum for shards on `devices` (main device first): Burn's collectives where the
    /// group supports them ([`model::is_cuda_group`]), else a gather on the main device.
    pub fn for_devices(devices: &[Device]) -> Self {
        let plain: Vec<Device> = devices.iter().map(|d| d.clone().inner()).collect();
        if plain.len() > 1 && model::is_cuda_group(&plain) {
            let context = DistributedContext::init(
                plain.clone(),
                DistributedConfig {
                    all_reduce_op: ReduceOperation::Sum,
                },
            );
            tracing::info!(
                "data parallel over {} CUDA GPUs: gradients all-reduced by Burn's collectives (NCCL)",
                plain.len()
            );
            Self::Collective {
                devices: plain,
                _context: context,
            }
        } else {
            Self::Gather(plain[0].clone())
        }
    }

    /// Whether the sum goes through Burn's collective operations.
    pub fn is_collective(&self) -> bool {
        matches!(self, Self::Collective { .. })
    }

    /// The shards' gradients of `module`'s parameters (one set per device, in order), summed,
    /// on the main device.
    pub fn sum<M: Module>(&self, module: &M, grads: Vec<GradientsParams>) -> GradientsParams {
        match self {
            Self::Gather(device) => all_reduce(module, grads, device),
            Self::Collective { devices, .. } => {
                let mut visitor = CollectiveSum {
                    shards: grads,
                    devices,
                    out: GradientsParams::new(),
                };
                module.visit(&mut visitor);
                visitor.out
            }
        }
    }
}

/// The all-reduce of a data-parallel step by gathering: the shards' gradients of `module`'s
/// parameters moved to `device` and summed in shard order (Burn's [`GradientsAccumulator`]).
pub fn all_reduce<M: Module>(
    module: &M,
    grads: Vec<GradientsParams>,
    device: &Device,
) -> GradientsParams {
    let mut acc = GradientsAccumulator::<M>::new();
    for g in grads {
        acc.accumulate(module, g.to_device(device, module));
    }
    acc.grads()
}

/// Visits every float parameter and all-reduces its shard gradients through Burn.
struct CollectiveSum<'a> {
    shards: Vec<GradientsParams>,
    devices: &'a [Device],
    out: GradientsParams,
}

impl CollectiveSum<'_> {
    fn reduce<const D: usize>(&mut self, id: ParamId) {
        let parts: Vec<Option<Tensor<D>>> =
            self.shards.iter_mut().map(|g| g.remove::<D>(id)).collect();
        let main = &self.devices[0];
        let reduced = if parts.iter().all(Option::is_some) {
            // Every device submits its part with the same group, then every result is
            // synchronised; the main device's copy is the one the optimiser steps with.
            let collectives: Vec<CollectiveTensor<D>> = parts
                .into_iter()
                .flatten()
                .map(|t| all_reduce_one(t, self.devices))
                .collect();
            let mut resolved = collectives.into_iter().map(CollectiveTensor::resolve);
            let first = resolved.next();
            resolved.for_each(drop);
            first
        } else {
            // A parameter some shards have no gradient for (it took no part in their loss):
            // the collective needs every device, so these few are gathered instead.
            parts
                .into_iter()
                .flatten()
                .map(|t| t.to_device(main))
                .reduce(|a, b| a + b)
        };
        if let Some(g) = reduced {
            self.out.register(id, g);
        }
    }
}

fn all_reduce_one<const D: usize>(t: Tensor<D>, devices: &[Device]) -> CollectiveTensor<D> {
    burn_all_reduce(t, ReduceOperation::Sum, devices.to_vec())
}

impl ModuleVisitor for CollectiveSum<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.reduce::<D>(param.id);
    }
}
