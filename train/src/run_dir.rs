//! The run directory: resolved config, JSONL log, plots, sample grids and checkpoints.
//!
//! ```text
//! RUN/config.toml                 the resolved config
//! RUN/log.jsonl                   one line per iteration (losses, learning rates, seconds)
//! RUN/validation.jsonl            one line per validation
//! RUN/loss.png, RUN/validation.png
//! RUN/samples/iter-K.png          prediction | target rows of the first validation batch
//! RUN/checkpoints/iter-K/         generator.safetensors (official keys + opts: `slr animate`
//!                                 loads it), discriminator.safetensors, optimizer.safetensors,
//!                                 state.json
//! RUN/checkpoints/latest          the name of the newest complete checkpoint
//! RUN/checkpoints/best            a copy of the best one on validation
//! ```
//! A checkpoint is written into a temporary folder that is renamed into place, and `latest` is
//! replaced (temp file + rename) only after that: an interruption leaves the previous one intact.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use model::{Checkpoint, RawTensor};
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The scalars of a checkpoint besides the tensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Iterations done.
    pub iteration: usize,
    /// Generator learning rate now.
    pub lr_g: f64,
    /// Discriminator learning rate now.
    pub lr_d: f64,
    /// Adam steps of the generator's optimiser.
    pub adam_g_step: u64,
    /// Adam steps of the discriminator's optimiser.
    pub adam_d_step: u64,
    /// The decayed joint-stage region weights `(fluid_region, rock_region)`.
    pub region_weights: (f32, f32),
    /// Best validation L1 so far.
    pub best_validation: Option<f64>,
    /// The stage.
    pub stage: String,
}

/// A checkpoint read back.
pub struct Loaded {
    /// Generator weights (official keys).
    pub generator: Checkpoint,
    /// Discriminator weights, when saved.
    pub discriminator: Option<Checkpoint>,
    /// `adam.{m,v}.<key>` of both optimisers, prefixed `g.` / `d.`.
    pub optimizer: BTreeMap<String, RawTensor>,
    /// Scalars.
    pub state: TrainState,
}

/// The folder of checkpoint `iteration`.
pub fn checkpoint_dir(run: &Path, iteration: usize) -> PathBuf {
    run.join("checkpoints").join(format!("iter-{iteration:07}"))
}

fn tensors_file(
    path: &Path,
    tensors: BTreeMap<String, RawTensor>,
    options: Option<serde_json::Value>,
) -> Result<()> {
    if tensors.is_empty() {
        return Ok(());
    }
    Checkpoint::from_tensors(path, tensors, options).save_safetensors(path, |_| true, &[])?;
    Ok(())
}

/// Writes a checkpoint atomically and points `latest` at it; returns its folder.
pub fn save(
    run: &Path,
    generator: BTreeMap<String, RawTensor>,
    options: serde_json::Value,
    discriminator: BTreeMap<String, RawTensor>,
    optimizer: BTreeMap<String, RawTensor>,
    state: &TrainState,
) -> Result<PathBuf> {
    let dir = checkpoint_dir(run, state.iteration);
    let root = run.join("checkpoints");
    std::fs::create_dir_all(&root).map_err(|e| Error::file(&root, e))?;
    let tmp = root.join(format!(".tmp-{}-{}", state.iteration, std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, e))?;
    tensors_file(&tmp.join("generator.safetensors"), generator, Some(options))?;
    tensors_file(&tmp.join("discriminator.safetensors"), discriminator, None)?;
    tensors_file(&tmp.join("optimizer.safetensors"), optimizer, None)?;
    let json = serde_json::to_string_pretty(state).expect("state serialises");
    std::fs::write(tmp.join("state.json"), json).map_err(|e| Error::file(&tmp, e))?;
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
    }
    std::fs::rename(&tmp, &dir).map_err(|e| Error::file(&dir, e))?;
    write_atomic(
        &root.join("latest"),
        dir.file_name().expect("named").to_string_lossy().as_bytes(),
    )?;
    Ok(dir)
}

/// Copies checkpoint folder `dir` to `RUN/checkpoints/best` (atomically).
pub fn mark_best(run: &Path, dir: &Path) -> Result<()> {
    let root = run.join("checkpoints");
    let tmp = root.join(format!(".tmp-best-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, e))?;
    for entry in std::fs::read_dir(dir).map_err(|e| Error::file(dir, e))? {
        let entry = entry.map_err(|e| Error::file(dir, e))?;
        std::fs::copy(entry.path(), tmp.join(entry.file_name()))
            .map_err(|e| Error::file(&entry.path(), e))?;
    }
    let best = root.join("best");
    if best.exists() {
        std::fs::remove_dir_all(&best).map_err(|e| Error::file(&best, e))?;
    }
    std::fs::rename(&tmp, &best).map_err(|e| Error::file(&best, e))
}

/// Keeps the newest `keep` iteration checkpoints.
pub fn prune(run: &Path, keep: usize) {
    let root = run.join("checkpoints");
    let Ok(entries) = std::fs::read_dir(&root) else {
        return;
    };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("iter-"))
        })
        .collect();
    dirs.sort();
    let n = dirs.len().saturating_sub(keep);
    for d in dirs.into_iter().take(n) {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        path.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default(),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).map_err(|e| Error::file(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::file(path, e))
}

/// The newest complete checkpoint of a run (what `--resume` continues from).
pub fn latest(run: &Path) -> Result<PathBuf> {
    let pointer = run.join("checkpoints").join("latest");
    let name = std::fs::read_to_string(&pointer)
        .map_err(|e| Error::file(&pointer, format!("no checkpoint to resume from ({e})")))?;
    Ok(run.join("checkpoints").join(name.trim()))
}

/// The generator file an `--init` path names: the file itself, a checkpoint folder's
/// `generator.safetensors`, or a run directory's latest one (`RUN/checkpoints/latest` is a
/// pointer file, so `RUN/checkpoints/latest/generator.safetensors` is resolved too).
pub fn init_file(path: &Path) -> Result<PathBuf> {
    if path.is_dir() {
        if path.join("checkpoints").is_dir() {
            return Ok(latest(path)?.join("generator.safetensors"));
        }
        return Ok(path.join("generator.safetensors"));
    }
    if !path.exists()
        && let (Some(file), Some(parent)) = (path.file_name(), path.parent())
        && parent.file_name().is_some_and(|n| n == "latest")
        && let Some(checkpoints) = parent.parent()
        && checkpoints.join("latest").is_file()
        && let Some(run) = checkpoints.parent()
    {
        return Ok(latest(run)?.join(file));
    }
    Ok(path.to_path_buf())
}

/// Reads checkpoint folder `dir` (or a run directory, meaning its latest checkpoint).
pub fn load(dir: &Path) -> Result<Loaded> {
    let dir = if dir.join("checkpoints").is_dir() {
        latest(dir)?
    } else {
        dir.to_path_buf()
    };
    let state_path = dir.join("state.json");
    let text = std::fs::read_to_string(&state_path).map_err(|e| Error::file(&state_path, e))?;
    let state: TrainState = serde_json::from_str(&text)
        .map_err(|e| Error::file(&state_path, format!("not a training state: {e}")))?;
    let generator = Checkpoint::open(&dir.join("generator.safetensors"))?;
    let d = dir.join("discriminator.safetensors");
    let discriminator = if d.exists() {
        Some(Checkpoint::open(&d)?)
    } else {
        None
    };
    let o = dir.join("optimizer.safetensors");
    let optimizer = if o.exists() {
        Checkpoint::open(&o)?.tensors().clone()
    } else {
        BTreeMap::new()
    };
    Ok(Loaded {
        generator,
        discriminator,
        optimizer,
        state,
    })
}
