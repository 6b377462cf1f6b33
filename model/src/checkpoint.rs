//! Official SLR-SFS checkpoints: `torch.save({"state_dict", "optimizerG", ..., "opts"})`.
//!
//! The tensors are read with `pytorch-reader` (no Python). Keys keep their official names with
//! the `model.module.` prefix of `BaseModel(DataParallel(...))` removed, so the code that loads a
//! layer names exactly the key segments of the official modules.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use pytorch_reader::{DType, PytorchReader};

use crate::{Error, Result};

/// A tensor of a checkpoint, as f32.
#[derive(Clone, Debug, PartialEq)]
pub struct RawTensor {
    /// Extents, outermost first.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub data: Vec<f32>,
}

/// The tensors of a checkpoint, by key; remembers which ones were used.
#[derive(Debug)]
pub struct Checkpoint {
    path: PathBuf,
    tensors: BTreeMap<String, RawTensor>,
    used: RefCell<BTreeSet<String>>,
}

const PREFIX: &str = "model.module.";

impl Checkpoint {
    /// Opens an official `.pth` (the weights under `state_dict`), a bare state dict, or a
    /// `.safetensors` file with the same keys.
    pub fn open(path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Checkpoint { path: path.to_path_buf(), reason };
        if !path.exists() {
            return Err(bad("no such file".into()));
        }
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("safetensors")) {
            return Self::open_safetensors(path);
        }
        let reader = PytorchReader::with_top_level_key(path, "state_dict")
            .or_else(|_| PytorchReader::new(path))
            .map_err(|e| bad(format!("not a PyTorch checkpoint: {e}")))?;
        let mut tensors = BTreeMap::new();
        for (name, t) in reader.tensors() {
            let bytes = t.read().map_err(|e| bad(format!("reading '{name}': {e}")))?;
            let data: Vec<f32> = match t.dtype() {
                DType::F32 => bytes.chunks_exact(4).map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]])).collect(),
                DType::F64 => bytes
                    .chunks_exact(8)
                    .map(|c| f64::from_ne_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
                    .collect(),
                other => return Err(bad(format!("tensor '{name}' has unsupported type {other:?}"))),
            };
            let key = name.strip_prefix(PREFIX).unwrap_or(name).to_string();
            tensors.insert(key, RawTensor { shape: t.shape().to_vec(), data });
        }
        if tensors.is_empty() {
            return Err(bad("the checkpoint holds no tensors".into()));
        }
        Ok(Self { path: path.to_path_buf(), tensors, used: RefCell::new(BTreeSet::new()) })
    }

    fn open_safetensors(path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Checkpoint { path: path.to_path_buf(), reason };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            let raw = view.data();
            let data: Vec<f32> = match view.dtype() {
                safetensors::Dtype::F32 => raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
                safetensors::Dtype::F64 => raw
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
                    .collect(),
                other => return Err(bad(format!("tensor '{name}' has unsupported type {other:?}"))),
            };
            let key = name.strip_prefix(PREFIX).unwrap_or(&name).to_string();
            tensors.insert(key, RawTensor { shape: view.shape().to_vec(), data });
        }
        if tensors.is_empty() {
            return Err(bad("the file holds no tensors".into()));
        }
        Ok(Self { path: path.to_path_buf(), tensors, used: RefCell::new(BTreeSet::new()) })
    }

    /// The file it came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether `key` exists.
    pub fn contains(&self, key: &str) -> bool {
        self.tensors.contains_key(key)
    }

    /// All keys.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    /// The tensor `key`, which must have `shape`; marks it used.
    pub fn get(&self, key: &str, shape: &[usize]) -> Result<&RawTensor> {
        let t = self.tensors.get(key).ok_or_else(|| Error::MissingKey { path: self.path.clone(), key: key.into() })?;
        if t.shape != shape {
            return Err(Error::Shape { path: self.path.clone(), key: key.into(), got: t.shape.clone(), expected: shape.to_vec() });
        }
        self.used.borrow_mut().insert(key.to_string());
        Ok(t)
    }

    /// Marks every key starting with `prefix` as used (for parts that are knowingly ignored,
    /// such as the NoiseBN noise layers, which contribute nothing in eval mode).
    pub fn mark_used(&self, prefix: &str) {
        let mut used = self.used.borrow_mut();
        for k in self.tensors.keys().filter(|k| k.starts_with(prefix)) {
            used.insert(k.clone());
        }
    }

    /// Keys under `prefix` that no layer used.
    pub fn unused(&self, prefix: &str) -> Vec<String> {
        let used = self.used.borrow();
        self.tensors.keys().filter(|k| k.starts_with(prefix) && !used.contains(*k)).cloned().collect()
    }
}
