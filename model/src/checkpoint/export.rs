//! Writing checkpoints back: a network's tensors under the keys it was loaded from
//! ([`state_dict`]) and clean copies as safetensors or Burn burnpack.

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::prelude::*;

use super::{Checkpoint, RawTensor, param_id};
use crate::{Error, Result};

impl Checkpoint {
    /// Writes the tensors whose key satisfies `keep` as a Burn `.bpk` (burnpack: f32, keys as
    /// here), with the options and `extra` entries in the metadata; written atomically.
    pub fn save_burnpack(
        &self,
        out: &Path,
        keep: impl Fn(&str) -> bool,
        extra: &[(&str, String)],
    ) -> Result<usize> {
        let bad = |reason: String| Error::Checkpoint {
            path: out.to_path_buf(),
            reason,
        };
        let tensors: Vec<burn_pack::Tensor> = self
            .tensors
            .iter()
            .filter(|(k, _)| keep(k))
            .map(|(k, t)| {
                let bytes = burn_pack::Bytes::from_bytes_vec(
                    t.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
                );
                burn_pack::Tensor::new(
                    k.clone(),
                    burn_pack::DType::F32,
                    burn_pack::Shape::from(t.shape.clone()),
                    None,
                    bytes,
                )
            })
            .collect();
        if tensors.is_empty() {
            return Err(bad("nothing to export (no tensor of that part)".into()));
        }
        let n = tensors.len();
        let mut w = burn_pack::Writer::new(tensors)
            .auto_extension(false)
            .overwrite(true);
        for (k, v) in extra {
            w = w.with_metadata(k, v);
        }
        if let Some(o) = &self.options {
            w = w.with_metadata("opts", &o.to_string());
        }
        w.write_to_file(out).map_err(|e| bad(e.to_string()))?;
        Ok(n)
    }

    /// Writes the tensors whose key satisfies `keep` as `.safetensors` (f32, keys as here),
    /// with the options and `extra` entries in the metadata; written atomically.
    pub fn save_safetensors(
        &self,
        out: &Path,
        keep: impl Fn(&str) -> bool,
        extra: &[(&str, String)],
    ) -> Result<usize> {
        let bad = |reason: String| Error::Checkpoint {
            path: out.to_path_buf(),
            reason,
        };
        let selected: Vec<(&String, &RawTensor)> =
            self.tensors.iter().filter(|(k, _)| keep(k)).collect();
        if selected.is_empty() {
            return Err(bad("nothing to export (no tensor of that part)".into()));
        }
        let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = selected
            .iter()
            .map(|(k, t)| {
                (
                    (*k).clone(),
                    t.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
                    t.shape.clone(),
                )
            })
            .collect();
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
            .iter()
            .map(|(k, b, shape)| {
                Ok((
                    k.clone(),
                    safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), b)
                        .map_err(|e| bad(e.to_string()))?,
                ))
            })
            .collect::<Result<_>>()?;
        let mut meta: std::collections::HashMap<String, String> = extra
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        if let Some(o) = &self.options {
            meta.insert("opts".into(), o.to_string());
        }
        let data = safetensors::serialize(views, Some(meta)).map_err(|e| bad(e.to_string()))?;
        formats::write_atomic(out, &data).map_err(|e| bad(e.reason()))?;
        Ok(selected.len())
    }
}

/// The tensors of `module` under the official keys it was loaded from: the inverse of loading
/// through [`Checkpoint::param`] / [`Checkpoint::running`] (`keys` from
/// [`Checkpoint::used_keys`]). Keys whose tensor is not in the module are left out. The
/// values are those of `module.valid()`, so running statistics include the latest update.
pub fn state_dict<M: Module>(module: &M, keys: &[String]) -> BTreeMap<String, RawTensor> {
    struct Collect<'a> {
        by_id: std::collections::HashMap<ParamId, &'a String>,
        out: BTreeMap<String, RawTensor>,
    }
    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(key) = self.by_id.get(&param.id) {
                let t = param.val();
                let shape = t.dims().to_vec();
                self.out.insert(
                    (*key).clone(),
                    RawTensor {
                        shape,
                        data: crate::tensor_to_vec(t),
                    },
                );
            }
        }
    }
    let mut c = Collect {
        by_id: keys.iter().map(|k| (param_id(k), k)).collect(),
        out: BTreeMap::new(),
    };
    module.valid().visit(&mut c);
    c.out
}
