//! Official SLR-SFS checkpoints: `torch.save({"state_dict", "optimizerG", ..., "opts"})`.
//!
//! The tensors are read with `pytorch-reader` (no Python). Keys keep their official names with
//! the `model.module.` prefix of `BaseModel(DataParallel(...))` removed, so the code that loads a
//! layer names exactly the key segments of the official modules.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use burn::module::{Param, ParamId, RunningState};
use burn::prelude::*;
use pytorch_reader::{DType, PytorchReader};

use crate::{Error, Result, tensor_from_vec};

mod export;
mod fresh;

pub use export::state_dict;
use fresh::Fresh;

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
    options: Option<serde_json::Value>,
    /// For [`Checkpoint::fresh`]: the generator of missing keys and what it generated.
    fresh: Option<RefCell<Fresh>>,
}

const PREFIX: &str = "model.module.";

impl Checkpoint {
    /// Opens an official `.pth` (the weights under `state_dict`), a bare state dict, or a
    /// `.safetensors` file with the same keys.
    pub fn open(path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        if !path.exists() {
            return Err(bad("no such file".into()));
        }
        if path.is_dir() {
            return Err(bad(
                "a folder, not a weights file: name the .pth, .safetensors or .bpk file in it"
                    .into(),
            ));
        }
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("safetensors"))
        {
            return Self::open_safetensors(path);
        }
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("bpk"))
        {
            return Self::open_burnpack(path);
        }
        let reader = PytorchReader::with_top_level_key(path, "state_dict")
            .or_else(|_| PytorchReader::new(path))
            .map_err(|e| bad(format!("not a PyTorch checkpoint: {e}")))?;
        let mut tensors = BTreeMap::new();
        for (name, t) in reader.tensors() {
            let bytes = t
                .read()
                .map_err(|e| bad(format!("reading '{name}': {e}")))?;
            let data: Vec<f32> = match t.dtype() {
                DType::F32 => f32s(&bytes),
                DType::F64 => f64s(&bytes),
                DType::F16 => f16s(&bytes, |b| half::f16::from_bits(b).to_f32()),
                DType::BF16 => f16s(&bytes, |b| half::bf16::from_bits(b).to_f32()),
                // Counters such as batch norm's `num_batches_tracked`.
                DType::I64 => i64s(&bytes),
                other => {
                    return Err(bad(format!(
                        "tensor '{name}' has unsupported type {other:?}"
                    )));
                }
            };
            let key = name.strip_prefix(PREFIX).unwrap_or(name).to_string();
            tensors.insert(
                key,
                RawTensor {
                    shape: t.shape().to_vec(),
                    data,
                },
            );
        }
        if tensors.is_empty() {
            return Err(bad("the checkpoint holds no tensors".into()));
        }
        let options = read_pth_options(path);
        Ok(Self::new(path, tensors, options))
    }

    fn open_burnpack(path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let reader = burn_pack::Reader::from_file(path)
            .map_err(|e| bad(format!("not a burnpack file: {e}")))?;
        let options = reader
            .metadata()
            .get("opts")
            .and_then(|o| serde_json::from_str(o).ok());
        let mut tensors = BTreeMap::new();
        for t in reader.into_tensors().map_err(|e| bad(e.to_string()))? {
            let (name, dtype, shape) = (t.name.clone(), t.dtype, t.shape.as_slice().to_vec());
            if dtype != burn_pack::DType::F32 {
                return Err(bad(format!(
                    "tensor '{name}' has unsupported type {dtype:?}"
                )));
            }
            let bytes = t.into_bytes().map_err(|e| bad(e.to_string()))?;
            let data = f32s(&bytes);
            tensors.insert(name, RawTensor { shape, data });
        }
        if tensors.is_empty() {
            return Err(bad("the file holds no tensors".into()));
        }
        Ok(Self::new(path, tensors, options))
    }

    fn open_safetensors(path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let st = safetensors::SafeTensors::deserialize(&bytes)
            .map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            let raw = view.data();
            let data: Vec<f32> = match view.dtype() {
                safetensors::Dtype::F32 => f32s(raw),
                safetensors::Dtype::F64 => f64s(raw),
                safetensors::Dtype::F16 => f16s(raw, |b| half::f16::from_bits(b).to_f32()),
                safetensors::Dtype::BF16 => f16s(raw, |b| half::bf16::from_bits(b).to_f32()),
                safetensors::Dtype::I64 => i64s(raw),
                other => {
                    return Err(bad(format!(
                        "tensor '{name}' has unsupported type {other:?}"
                    )));
                }
            };
            let key = name.strip_prefix(PREFIX).unwrap_or(&name).to_string();
            tensors.insert(
                key,
                RawTensor {
                    shape: view.shape().to_vec(),
                    data,
                },
            );
        }
        if tensors.is_empty() {
            return Err(bad("the file holds no tensors".into()));
        }
        let options = st_metadata(&bytes)
            .and_then(|m| m.get("opts").and_then(|o| serde_json::from_str(o).ok()));
        Ok(Self::new(path, tensors, options))
    }

    fn new(
        path: &Path,
        tensors: BTreeMap<String, RawTensor>,
        options: Option<serde_json::Value>,
    ) -> Self {
        Self {
            path: path.to_path_buf(),
            tensors,
            used: RefCell::new(BTreeSet::new()),
            options,
            fresh: None,
        }
    }

    /// A checkpoint that creates every key a network asks for, initialised as PyTorch's
    /// `reset_parameters` does (the official `opt.init = ''`): weights and biases
    /// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`, spectral-norm vectors `u`, `v` after 15 power
    /// iterations on the weight, batch-norm statistics mean 0 and variance 1. Same `seed`,
    /// same tensors.
    pub fn fresh(seed: u64, options: Option<serde_json::Value>) -> Self {
        use rand::SeedableRng;
        let mut c = Self::new(
            Path::new("<fresh initialisation>"),
            BTreeMap::new(),
            options,
        );
        c.fresh = Some(RefCell::new(Fresh {
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            generated: BTreeMap::new(),
        }));
        c
    }

    /// The same checkpoint, creating the keys it lacks as [`Checkpoint::fresh`] does (e.g. the
    /// alpha networks of a stage-3 run that starts from stage-1 and stage-2 weights).
    pub fn or_fresh(mut self, seed: u64) -> Self {
        use rand::SeedableRng;
        self.fresh = Some(RefCell::new(Fresh {
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            generated: BTreeMap::new(),
        }));
        self
    }

    /// The keys that were created rather than read (see [`Checkpoint::or_fresh`]).
    pub fn generated_keys(&self) -> Vec<String> {
        self.fresh
            .as_ref()
            .map(|f| f.borrow().generated.keys().cloned().collect())
            .unwrap_or_default()
    }

    /// Whether [`Checkpoint::get`] can give `key`: it is stored, or the checkpoint creates
    /// missing keys ([`Checkpoint::fresh`], [`Checkpoint::or_fresh`]).
    pub fn provides(&self, key: &str) -> bool {
        self.tensors.contains_key(key) || self.fresh.is_some()
    }

    /// The file it came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A checkpoint from tensors in memory (keys without `model.module.`).
    pub fn from_tensors(
        path: &Path,
        tensors: BTreeMap<String, RawTensor>,
        options: Option<serde_json::Value>,
    ) -> Self {
        Self::new(path, tensors, options)
    }

    /// The options stored with the weights: the official `opts` (an `argparse.Namespace`,
    /// read from the pickle without executing it) or our safetensors metadata `opts`.
    pub fn options(&self) -> Option<&serde_json::Value> {
        self.options.as_ref()
    }

    /// An integer option.
    pub fn option_usize(&self, key: &str) -> Option<usize> {
        self.options
            .as_ref()?
            .get(key)?
            .as_u64()
            .map(|v| v as usize)
    }

    /// The tensors, by key.
    pub fn tensors(&self) -> &BTreeMap<String, RawTensor> {
        &self.tensors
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
    pub fn get(&self, key: &str, shape: &[usize]) -> Result<RawTensor> {
        let t = match (self.tensors.get(key), &self.fresh) {
            (Some(t), _) => t.clone(),
            (None, Some(fresh)) => fresh.borrow_mut().tensor(key, shape),
            (None, None) => {
                return Err(Error::MissingKey {
                    path: self.path.clone(),
                    key: key.into(),
                });
            }
        };
        if t.shape != shape {
            return Err(Error::Shape {
                path: self.path.clone(),
                key: key.into(),
                got: t.shape.clone(),
                expected: shape.to_vec(),
            });
        }
        self.used.borrow_mut().insert(key.to_string());
        Ok(t)
    }

    /// The tensor `key` as a parameter whose id is derived from the key ([`param_id`]), so
    /// that optimiser states saved with one run find their parameters in the next.
    pub fn param<const D: usize>(
        &self,
        key: &str,
        shape: [usize; D],
        device: &Device,
    ) -> Result<Param<Tensor<D>>> {
        let t = self.get(key, &shape)?;
        let mut param = Param::from_tensor(tensor_from_vec(t.data, shape, device));
        param.id = param_id(key);
        Ok(param)
    }

    /// The buffer `key` (batch-norm statistics, spectral-norm vectors): not trained, updated by
    /// the forward pass in training mode.
    pub fn running<const D: usize>(
        &self,
        key: &str,
        shape: [usize; D],
        device: &Device,
    ) -> Result<RunningState<Tensor<D>>> {
        let t = self.get(key, &shape)?;
        Ok(RunningState::with_id(
            param_id(key),
            tensor_from_vec(t.data, shape, device),
        ))
    }

    /// Every key a network took from this checkpoint (read or freshly generated).
    pub fn used_keys(&self) -> Vec<String> {
        self.used.borrow().iter().cloned().collect()
    }

    /// Marks every key starting with `prefix` as used (for parts that are knowingly ignored,
    /// such as the NoiseBN noise layers, which contribute nothing in eval mode).
    pub fn mark_used(&self, prefix: &str) {
        let mut used = self.used.borrow_mut();
        for k in self.tensors.keys().filter(|k| k.starts_with(prefix)) {
            used.insert(k.clone());
        }
    }

    /// Logs one warning when some keys were not read by the network `what` loaded from this
    /// file (a sign of another architecture or a renamed layer; missing keys are errors).
    pub fn warn_unused(&self, what: &str) {
        self.warn_unused_in("", what);
    }

    /// [`Checkpoint::warn_unused`] for the keys under `prefix` only (the network's own family,
    /// in a file that also holds other networks).
    pub fn warn_unused_in(&self, prefix: &str, what: &str) {
        let unused = self.unused(prefix);
        if let Some(first) = unused.first() {
            tracing::warn!(
                "{}: {} key(s) {what} does not read, e.g. '{first}'",
                self.path.display(),
                unused.len()
            );
        }
    }

    /// Keys under `prefix` that no layer used.
    pub fn unused(&self, prefix: &str) -> Vec<String> {
        let used = self.used.borrow();
        self.tensors
            .keys()
            .filter(|k| k.starts_with(prefix) && !used.contains(*k))
            .cloned()
            .collect()
    }
}

/// The parameter id of an official key (64-bit FNV-1a of its bytes): stable across runs.
pub fn param_id(key: &str) -> ParamId {
    let h = key.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    ParamId::from(h)
}

/// Little-endian f32 values (the byte order of every format read here).
fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Little-endian f64 values, as f32.
fn f64s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
        .collect()
}

/// Little-endian 16-bit floats (`f16` or `bf16`, decoded by `to_f32`), as f32.
fn f16s(bytes: &[u8], to_f32: fn(u16) -> f32) -> Vec<f32> {
    bytes
        .chunks_exact(2)
        .map(|c| to_f32(u16::from_le_bytes([c[0], c[1]])))
        .collect()
}

/// Little-endian i64 values (counters), as f32.
fn i64s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
        .collect()
}

/// The metadata of a safetensors file.
fn st_metadata(bytes: &[u8]) -> Option<std::collections::HashMap<String, String>> {
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).ok()?;
    meta.metadata().clone()
}

/// The `opts` of an official checkpoint: the zip's `data.pkl`, unpickled without executing
/// anything (`argparse.Namespace` -> its attribute dict). `None` when absent or unreadable.
fn read_pth_options(path: &Path) -> Option<serde_json::Value> {
    let file = std::fs::File::open(path).ok()?;
    let mut zip = zip::ZipArchive::new(file).ok()?;
    let name = zip
        .file_names()
        .filter_map(|n| n.ok())
        .find(|n| n.ends_with("/data.pkl") || n == "data.pkl")?
        .to_string();
    let mut entry = zip.by_name(&name).ok()?;
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut entry, &mut bytes).ok()?;
    let root = formats::pickle::unpickle(&bytes).ok()?;
    let opts = root.get("opts")?.to_json();
    opts.is_object().then_some(opts)
}
