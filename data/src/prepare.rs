//! `slr prepare`: validate every clip of a dataset, compute the averaged backgrounds that are
//! missing (`avr_image/<id>.png`, the official `average_gt_video.py` arithmetic) and write an
//! index of the clips. A bad clip is reported and skipped; the run goes on.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::frames::mean_image;
use crate::{Clip, Dataset, DatasetKind, Result, Split, clip_motion};

/// What `prepare` knows about one good clip.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IndexEntry {
    /// Clip id.
    pub id: String,
    /// Split.
    pub split: Split,
    /// Number of frames.
    pub frames: usize,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// The averaged background, relative to the output folder.
    pub background: String,
    /// Whether rock labels exist.
    pub rocks: bool,
    /// Whether an input still exists.
    pub input: bool,
    /// The align value, when listed.
    pub align: Option<u32>,
    /// Whether the clip is in the shallow list.
    pub shallow: bool,
}

/// The index file: clips by id, and the failures of the last run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Index {
    /// The layout.
    pub dataset: Option<DatasetKind>,
    /// Good clips.
    pub clips: BTreeMap<String, IndexEntry>,
    /// Bad clips: id -> the error.
    pub failed: BTreeMap<String, String>,
}

/// Options of [`prepare`].
#[derive(Clone, Debug)]
pub struct PrepareOptions {
    /// Where `avr_image/` and the index go (default: the dataset root).
    pub out: Option<PathBuf>,
    /// Process clip `k` only if `k % n == i` (`(i, n)`, 0-based).
    pub shard: (usize, usize),
}

impl Default for PrepareOptions {
    fn default() -> Self {
        Self {
            out: None,
            shard: (0, 1),
        }
    }
}

/// What happened to one clip.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ClipOutcome {
    /// Validated (and its background computed).
    Done,
    /// Already in the index from an earlier run.
    Skipped,
    /// Bad: the error, naming the file.
    Failed(String),
}

/// The result of a run.
#[derive(Clone, Debug, Default)]
pub struct PrepareSummary {
    /// Clips validated in this run.
    pub done: usize,
    /// Clips already finished.
    pub skipped: usize,
    /// Bad clips: id and error.
    pub failed: Vec<(String, String)>,
    /// The index file written.
    pub index: PathBuf,
}

/// The index file of a shard: `index.json`, or `index-<i>-of-<n>.json`.
pub fn index_path(out: &Path, shard: (usize, usize)) -> PathBuf {
    if shard.1 <= 1 {
        out.join("index.json")
    } else {
        out.join(format!("index-{}-of-{}.json", shard.0 + 1, shard.1))
    }
}

/// All clips of a dataset root (Holynski: train and validation).
pub fn all_clips(kind: DatasetKind, root: &Path) -> Result<Vec<Clip>> {
    Ok(match kind {
        DatasetKind::Holynski => {
            let mut clips = Dataset::open(kind, root, Split::Train)?.clips;
            if root.join("validation").is_dir()
                && let Ok(v) = Dataset::open(kind, root, Split::Validation)
            {
                clips.extend(v.clips);
            }
            clips
        }
        _ => Dataset::open(kind, root, Split::Train)?.clips,
    })
}

fn check_clip(clip: &Clip, out: &Path) -> Result<IndexEntry> {
    let source = crate::check_clip_header(clip)?;
    let (w, h) = source.size();
    clip_motion(clip, w, h)?;
    if let Some(p) = &clip.input {
        crate::read_image(p)?;
    }
    let rel = format!("avr_image/{}.png", clip.id);
    let bg = out.join(&rel);
    if bg.is_file() {
        let img = crate::read_image(&bg)?;
        if (img.width() as usize, img.height() as usize) != (w, h) {
            return Err(crate::Error::file(
                &bg,
                format!("is {}x{}, the clip {w}x{h}", img.width(), img.height()),
            ));
        }
    } else {
        let mean = source.mean()?;
        let img = mean_image(&mean, w, h);
        std::fs::create_dir_all(out.join("avr_image"))
            .map_err(|e| crate::Error::file(out.join("avr_image"), e.to_string()))?;
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| crate::Error::file(&bg, e.to_string()))?;
        formats::write_atomic(&bg, &bytes)?;
    }
    Ok(IndexEntry {
        id: clip.id.clone(),
        split: clip.split,
        frames: source.len(),
        width: w,
        height: h,
        background: rel,
        rocks: clip.rocks.is_some(),
        input: clip.input.is_some(),
        align: clip.align,
        shallow: clip.shallow,
    })
}

/// Runs the preparation; `on_clip(k, total, id, outcome)` reports each clip of the shard.
pub fn prepare(
    kind: DatasetKind,
    root: &Path,
    opts: &PrepareOptions,
    mut on_clip: impl FnMut(usize, usize, &str, &ClipOutcome),
) -> Result<PrepareSummary> {
    let (i, n) = opts.shard;
    if n == 0 || i >= n {
        return Err(crate::Error::Layout {
            path: root.to_path_buf(),
            reason: format!("shard {}/{n} does not exist", i + 1),
        });
    }
    if !root.is_dir() {
        return Err(crate::Error::Layout {
            path: root.to_path_buf(),
            reason: if root.exists() {
                "is a file, not a dataset folder".into()
            } else {
                "no such folder".into()
            },
        });
    }
    let out = opts.out.clone().unwrap_or_else(|| root.to_path_buf());
    std::fs::create_dir_all(&out).map_err(|e| crate::Error::file(&out, e.to_string()))?;
    let index_file = index_path(&out, opts.shard);
    let mut index: Index = match std::fs::read_to_string(&index_file) {
        Ok(text) => serde_json::from_str(&text).unwrap_or_default(),
        Err(_) => Index::default(),
    };
    index.dataset = Some(kind);
    index.failed.clear();
    let clips: Vec<Clip> = all_clips(kind, root)?
        .into_iter()
        .enumerate()
        .filter(|(k, _)| k % n == i)
        .map(|(_, c)| c)
        .collect();
    let mut summary = PrepareSummary {
        index: index_file.clone(),
        ..Default::default()
    };
    for (k, clip) in clips.iter().enumerate() {
        let finished = index.clips.contains_key(&clip.id)
            && out.join(&index.clips[&clip.id].background).is_file();
        let outcome = if finished {
            summary.skipped += 1;
            ClipOutcome::Skipped
        } else {
            match check_clip(clip, &out) {
                Ok(entry) => {
                    index.clips.insert(clip.id.clone(), entry);
                    summary.done += 1;
                    ClipOutcome::Done
                }
                Err(e) => {
                    index.clips.remove(&clip.id);
                    index.failed.insert(clip.id.clone(), e.to_string());
                    summary.failed.push((clip.id.clone(), e.to_string()));
                    ClipOutcome::Failed(e.to_string())
                }
            }
        };
        on_clip(k, clips.len(), &clip.id, &outcome);
        // Written after every clip: an interrupted run keeps what it finished.
        let json = serde_json::to_string_pretty(&index).expect("serialisable");
        formats::write_atomic(&index_file, json.as_bytes())?;
    }
    if clips.is_empty() {
        let json = serde_json::to_string_pretty(&index).expect("serialisable");
        formats::write_atomic(&index_file, json.as_bytes())?;
    }
    Ok(summary)
}
