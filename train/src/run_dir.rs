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
//! RUN/checkpoints/latest          a link to the newest complete checkpoint
//! RUN/checkpoints/best            a copy of the best one on validation
//! ```
//! A checkpoint is written into a temporary folder, flushed to the disk and renamed into place,
//! and `latest` is replaced (a new link + rename) only after that; `best` is swapped in
//! atomically. An interruption leaves the previous ones intact, and [`repair`] (run on resume)
//! removes what it left.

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
    /// The iteration of the checkpoint that scored [`Self::best_validation`] (what
    /// `checkpoints/best` holds); absent in runs written before it was recorded.
    #[serde(default)]
    pub best_iteration: Option<usize>,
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
///
/// The files are written into `checkpoints/.tmp-<iter>-<pid>`, flushed to the disk, and the
/// folder is renamed into place; `latest` is switched (a link replaced by rename) only after
/// that. Leftovers of an interrupted earlier save are removed first.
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
    let tmp = formats::atomic::temp_dir(&root, &state.iteration.to_string())
        .map_err(|e| Error::file(&root, e.reason()))?;
    let written = (|| -> Result<()> {
        tensors_file(&tmp.join("generator.safetensors"), generator, Some(options))?;
        tensors_file(&tmp.join("discriminator.safetensors"), discriminator, None)?;
        tensors_file(&tmp.join("optimizer.safetensors"), optimizer, None)?;
        let json = serde_json::to_string_pretty(state).expect("state serialises");
        std::fs::write(tmp.join("state.json"), json).map_err(|e| Error::file(&tmp, e))?;
        formats::atomic::sync_tree(&tmp).map_err(|e| Error::file(&tmp, e))?;
        formats::atomic::replace_dir(&tmp, &dir).map_err(|e| Error::file(&dir, e.reason()))
    })();
    if let Err(e) = written {
        // A full disk must not leave a checkpoint-sized temporary behind.
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    point_latest(&root, &dir)?;
    Ok(dir)
}

/// Points `checkpoints/latest` at checkpoint folder `dir`: a relative link on Unix (so that
/// `.../latest` works as a folder wherever a checkpoint folder is accepted), replaced by one
/// rename; a text file holding the folder's name elsewhere.
#[cfg(unix)]
fn point_latest(root: &Path, dir: &Path) -> Result<()> {
    let name = dir.file_name().expect("named");
    let latest = root.join("latest");
    let tmp = root.join(format!(".latest.tmp{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(name, &tmp).map_err(|e| Error::file(&latest, e))?;
    if latest.is_dir() && !latest.is_symlink() {
        // A copied run whose link became a folder.
        let _ = std::fs::remove_dir_all(&latest);
    }
    std::fs::rename(&tmp, &latest).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::file(&latest, e)
    })?;
    formats::atomic::sync_dir(root);
    Ok(())
}

#[cfg(not(unix))]
fn point_latest(root: &Path, dir: &Path) -> Result<()> {
    let name = dir.file_name().expect("named");
    Ok(formats::write_atomic(
        &root.join("latest"),
        name.to_string_lossy().as_bytes(),
    )?)
}

/// The name of the temporary folder [`mark_best`] fills.
fn best_tmp(root: &Path) -> PathBuf {
    root.join(format!(".tmp-best-{}", std::process::id()))
}

/// Copies checkpoint folder `dir` to `RUN/checkpoints/best`: the copy is written beside it and
/// flushed, then the two are swapped atomically, so that at every instant a complete `best`
/// exists (the old one until the swap, the new one after it).
pub fn mark_best(run: &Path, dir: &Path) -> Result<()> {
    let root = run.join("checkpoints");
    formats::atomic::remove_stale(&root, ".tmp-best-");
    let tmp = best_tmp(&root);
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::file(&tmp, e))?;
    let copied = (|| -> Result<()> {
        for entry in std::fs::read_dir(dir).map_err(|e| Error::file(dir, e))? {
            let entry = entry.map_err(|e| Error::file(dir, e))?;
            std::fs::copy(entry.path(), tmp.join(entry.file_name()))
                .map_err(|e| Error::file(&entry.path(), e))?;
        }
        formats::atomic::sync_tree(&tmp).map_err(|e| Error::file(&tmp, e))?;
        let best = root.join("best");
        formats::atomic::replace_dir(&tmp, &best).map_err(|e| Error::file(&best, e.reason()))
    })();
    if copied.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    copied
}

/// Repairs what an interrupted save or best swap left in a run, before it is resumed: removes
/// the temporary folders and files of dead processes, puts back a `best` that an interrupted
/// swap had set aside, and re-copies `best` from the checkpoint the run records as best
/// ([`TrainState::best_iteration`] of `latest`) when `best` is missing or holds another one.
/// Returns what it did, one line per repair.
pub fn repair(run: &Path) -> Result<Vec<String>> {
    let root = run.join("checkpoints");
    let mut done = Vec::new();
    let mut removed = formats::atomic::remove_stale(&root, ".tmp-")
        + formats::atomic::remove_stale(&root, ".latest.tmp");
    for name in [
        "config.toml",
        "log.jsonl",
        "validation.jsonl",
        "loss.png",
        "validation.png",
    ] {
        removed += formats::atomic::remove_stale(run, &format!(".{name}.tmp"));
    }
    if removed > 0 {
        done.push(format!("removed {removed} leftovers of interrupted writes"));
    }
    let best = root.join("best");
    if let Ok(entries) = std::fs::read_dir(&root) {
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with(".tmp-best-") && name.ends_with(".old") {
                let new = p.with_file_name(name.trim_end_matches(".old"));
                if formats::atomic::repair_swap(&new, &best) {
                    done.push(
                        "put back the best checkpoint an interrupted swap had set aside".into(),
                    );
                } else {
                    let _ = std::fs::remove_dir_all(&p);
                }
            }
        }
    }
    let Ok(latest) = latest(run) else {
        return Ok(done);
    };
    let Some(want) = read_state(&latest).ok().and_then(|s| s.best_iteration) else {
        return Ok(done);
    };
    let have = read_state(&best).ok().map(|s| s.iteration);
    if have != Some(want) {
        let source = checkpoint_dir(run, want);
        if source.join("state.json").is_file() {
            mark_best(run, &source)?;
            done.push(format!(
                "best was {} but the run records iteration {want}: copied it again",
                have.map_or("missing".to_string(), |i| format!("iteration {i}"))
            ));
        } else {
            tracing::warn!(
                best = ?have,
                recorded = want,
                "checkpoints/best does not hold the best checkpoint and that one is gone"
            );
        }
    }
    Ok(done)
}

/// Cuts `RUN/log.jsonl` and `RUN/validation.jsonl` back to the lines of iterations up to
/// `iteration` (the checkpoint a resumed run continues from), so that the iterations a crash
/// made after its last checkpoint are not logged twice. Each file is rewritten atomically.
pub fn truncate_logs(run: &Path, iteration: usize) -> Result<()> {
    for name in ["log.jsonl", "validation.jsonl"] {
        let path = run.join(name);
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let keep: String = text
            .lines()
            .filter(|line| {
                serde_json::from_str::<serde_json::Value>(line)
                    .ok()
                    .and_then(|v| v.get("iteration").and_then(|i| i.as_u64()))
                    .is_some_and(|i| i as usize <= iteration)
            })
            .flat_map(|line| [line, "\n"])
            .collect();
        if keep.len() != text.len() {
            formats::write_atomic(&path, keep.as_bytes())?;
        }
    }
    Ok(())
}

fn read_state(dir: &Path) -> Result<TrainState> {
    let path = dir.join("state.json");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::file(&path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::file(&path, format!("not a training state: {e}")))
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

/// The newest complete checkpoint of a run (what `--resume` continues from): the folder
/// `RUN/checkpoints/latest` links to (or, in runs written before links, names).
pub fn latest(run: &Path) -> Result<PathBuf> {
    let root = run.join("checkpoints");
    let pointer = root.join("latest");
    if let Ok(target) = std::fs::read_link(&pointer) {
        return Ok(root.join(target));
    }
    if pointer.is_dir() {
        return Ok(pointer);
    }
    let name = std::fs::read_to_string(&pointer)
        .map_err(|e| Error::file(&pointer, format!("no checkpoint to resume from ({e})")))?;
    Ok(root.join(name.trim()))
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

/// The generator file that inference (`slr animate`, `eval`, `export`, `info`) reads for
/// `path`: a checkpoint file as it is; a checkpoint folder (`.../iter-K`, `.../best`,
/// `.../latest`) its `generator.safetensors`; a run directory its best checkpoint's generator
/// (its latest when it has no `best`). The second value says which, for the output, when
/// `path` named a run directory.
pub fn inference_generator(path: &Path) -> Result<(PathBuf, Option<String>)> {
    if path.is_dir() {
        if path.join("checkpoints").is_dir() {
            let best = path.join("checkpoints").join("best");
            let (dir, which) = if best.join("generator.safetensors").is_file() {
                let iteration = read_state(&best).ok().map(|s| s.iteration);
                (
                    best,
                    match iteration {
                        Some(i) => format!("its best checkpoint (iteration {i})"),
                        None => "its best checkpoint".to_string(),
                    },
                )
            } else {
                (
                    latest(path)?,
                    "its latest checkpoint (the run has no best yet)".to_string(),
                )
            };
            let file = dir.join("generator.safetensors");
            let note = format!(
                "{} is a run directory: using {}, {}",
                path.display(),
                which,
                file.display()
            );
            return Ok((file, Some(note)));
        }
        let file = path.join("generator.safetensors");
        if !file.is_file() {
            return Err(Error::file(
                path,
                "is a folder without generator.safetensors (give a checkpoint file, a checkpoint folder such as RUN/checkpoints/best, or a run directory)",
            ));
        }
        return Ok((file, None));
    }
    init_file(path).map(|f| (f, None))
}

/// Reads checkpoint folder `dir` (or a run directory, meaning its latest checkpoint).
pub fn load(dir: &Path) -> Result<Loaded> {
    let dir = if dir.join("checkpoints").is_dir() {
        latest(dir)?
    } else {
        dir.to_path_buf()
    };
    let state = read_state(&dir)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn state(iteration: usize, best: Option<usize>) -> TrainState {
        TrainState {
            iteration,
            lr_g: 1e-4,
            lr_d: 4e-4,
            adam_g_step: iteration as u64,
            adam_d_step: 0,
            region_weights: (1.0, 1.0),
            best_validation: best.map(|b| b as f64),
            best_iteration: best,
            stage: "fluid".into(),
        }
    }

    fn tensors(v: f32) -> BTreeMap<String, RawTensor> {
        let mut t = BTreeMap::new();
        t.insert(
            "w".to_string(),
            RawTensor {
                shape: vec![2],
                data: vec![v, v],
            },
        );
        t
    }

    fn save_at(run: &Path, iteration: usize, best: Option<usize>) -> PathBuf {
        save(
            run,
            tensors(iteration as f32),
            serde_json::json!({}),
            BTreeMap::new(),
            BTreeMap::new(),
            &state(iteration, best),
        )
        .unwrap()
    }

    #[test]
    fn latest_is_a_link_and_best_is_swapped_whole() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let one = save_at(run, 1, Some(1));
        mark_best(run, &one).unwrap();
        let two = save_at(run, 2, Some(2));
        mark_best(run, &two).unwrap();
        assert_eq!(latest(run).unwrap(), two);
        let latest_dir = run.join("checkpoints/latest");
        assert!(latest_dir.is_symlink() && latest_dir.join("state.json").is_file());
        assert_eq!(
            read_state(&run.join("checkpoints/best")).unwrap().iteration,
            2
        );
        let names: Vec<String> = std::fs::read_dir(run.join("checkpoints"))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    }

    #[test]
    fn repair_removes_leftovers_and_restores_a_stale_or_missing_best() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let one = save_at(run, 1, Some(1));
        mark_best(run, &one).unwrap();
        // Killed after saving iteration 2 (recorded as best) but before `best` was replaced,
        // with a half-written checkpoint and temporary files of a dead process beside it.
        save_at(run, 2, Some(2));
        let root = run.join("checkpoints");
        std::fs::create_dir(root.join(".tmp-3-999999999")).unwrap();
        std::fs::write(root.join(".tmp-3-999999999/generator.safetensors"), b"half").unwrap();
        std::fs::create_dir(root.join(".tmp-best-999999999")).unwrap();
        std::fs::write(root.join(".latest.tmp999999999"), b"").unwrap();
        std::fs::write(run.join(".log.jsonl.tmp999999999"), b"").unwrap();
        let done = repair(run).unwrap();
        assert_eq!(done.len(), 2, "{done:?}");
        assert_eq!(read_state(&root.join("best")).unwrap().iteration, 2);
        let hidden: Vec<String> = std::fs::read_dir(&root)
            .unwrap()
            .chain(std::fs::read_dir(run).unwrap())
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(hidden.is_empty(), "{hidden:?}");
        // A missing best is copied again too; a consistent run needs no repair.
        std::fs::remove_dir_all(root.join("best")).unwrap();
        assert_eq!(repair(run).unwrap().len(), 1);
        assert!(repair(run).unwrap().is_empty());
    }

    #[test]
    fn logs_are_cut_back_to_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let lines: String = (1..=7)
            .map(|i| format!("{{\"iteration\": {i}}}\n"))
            .collect();
        std::fs::write(run.join("log.jsonl"), &lines).unwrap();
        std::fs::write(
            run.join("validation.jsonl"),
            "{\"iteration\": 0}\n{\"iteration\": 5}\n{\"iteration\": 6}\n",
        )
        .unwrap();
        truncate_logs(run, 5).unwrap();
        let log = std::fs::read_to_string(run.join("log.jsonl")).unwrap();
        assert_eq!(log.lines().count(), 5);
        let val = std::fs::read_to_string(run.join("validation.jsonl")).unwrap();
        assert_eq!(val, "{\"iteration\": 0}\n{\"iteration\": 5}\n");
    }
}
