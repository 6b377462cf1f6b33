//! Adam exactly as `torch.optim.Adam` (bias-corrected moments, `eps` added to the corrected
//! root), applied to a Burn module through a [`ModuleMapper`]; the state is kept per parameter
//! and saved under the parameters' official keys, so that a resumed run continues exactly.

use std::collections::{BTreeMap, HashMap};

use burn::module::{Module, ModuleMapper, Param, ParamId};
use burn::optim::GradientsParams;
use burn::prelude::*;
use model::{RawTensor, param_id, tensor_from_vec, tensor_to_vec};

/// Adam's moments for every parameter it has updated, and its step count.
#[derive(Clone, Debug, Default)]
pub struct Adam {
    /// `(beta1, beta2)`.
    pub betas: (f64, f64),
    /// Added to `sqrt(v_hat)`.
    pub epsilon: f64,
    /// Steps taken.
    pub step: u64,
    moments: HashMap<ParamId, (Tensor<1>, Tensor<1>)>,
}

impl Adam {
    /// A fresh optimiser.
    pub fn new(betas: (f64, f64), epsilon: f64) -> Self {
        Self {
            betas,
            epsilon,
            step: 0,
            moments: HashMap::new(),
        }
    }

    /// One step with learning rate `lr` on every parameter of `module` that has a gradient in
    /// `grads` (parameters without one are left as they are). The gradients are those of
    /// `GradientsParams::from_grads(loss.backward(), &module)`, or their all-reduced sum over
    /// the devices of a data-parallel step.
    pub fn step<M: Module>(&mut self, module: M, grads: &GradientsParams, lr: f64) -> M {
        self.step += 1;
        let mut m = Mapper {
            adam: self,
            grads,
            lr,
        };
        module.map(&mut m)
    }

    /// The moments under `keys` (the official keys of the parameters), as
    /// `adam.m.<key>` / `adam.v.<key>` tensors.
    pub fn state(&self, keys: &[String]) -> BTreeMap<String, RawTensor> {
        let mut out = BTreeMap::new();
        for k in keys {
            if let Some((m, v)) = self.moments.get(&param_id(k)) {
                let n = m.dims()[0];
                out.insert(
                    format!("adam.m.{k}"),
                    RawTensor {
                        shape: vec![n],
                        data: tensor_to_vec(m.clone()),
                    },
                );
                out.insert(
                    format!("adam.v.{k}"),
                    RawTensor {
                        shape: vec![n],
                        data: tensor_to_vec(v.clone()),
                    },
                );
            }
        }
        out
    }

    /// Restores moments written by [`Adam::state`] (on `device`, a plain device).
    pub fn restore(&mut self, state: &BTreeMap<String, RawTensor>, step: u64, device: &Device) {
        self.step = step;
        for (k, m) in state {
            let Some(key) = k.strip_prefix("adam.m.") else {
                continue;
            };
            let Some(v) = state.get(&format!("adam.v.{key}")) else {
                continue;
            };
            let n = m.data.len();
            self.moments.insert(
                param_id(key),
                (
                    tensor_from_vec(m.data.clone(), [n], device),
                    tensor_from_vec(v.data.clone(), [n], device),
                ),
            );
        }
    }
}

struct Mapper<'a> {
    adam: &'a mut Adam,
    grads: &'a GradientsParams,
    lr: f64,
}

impl ModuleMapper for Mapper<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let Some(grad) = self.grads.get::<D>(id) else {
            return Param::from_mapped_value(id, tensor, mapper);
        };
        let shape = tensor.dims();
        let n: usize = shape.iter().product();
        let (b1, b2) = self.adam.betas;
        let t = self.adam.step as i32;
        let g = grad.reshape([n]);
        let (m, v) = match self.adam.moments.remove(&id) {
            Some((m, v)) => (
                m * b1 + g.clone() * (1.0 - b1),
                v * b2 + g.clone().powi_scalar(2) * (1.0 - b2),
            ),
            None => (
                g.clone() * (1.0 - b1),
                g.clone().powi_scalar(2) * (1.0 - b2),
            ),
        };
        let m_hat = m.clone() / (1.0 - b1.powi(t));
        let v_hat = v.clone() / (1.0 - b2.powi(t));
        let update = m_hat / (v_hat.sqrt() + self.adam.epsilon) * self.lr;
        self.adam.moments.insert(id, (m, v));
        let value = tensor.inner() - update.reshape(shape);
        let value = Tensor::from_inner(value).require_grad();
        Param::from_mapped_value(id, value, mapper)
    }
}
