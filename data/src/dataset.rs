//! Dataset layouts on disk, read as they are (no conversion):
//!
//! - **Holynski** (`eulerian_data/`): `train/<id>_gt.mp4`, `<id>_motion.pth`, `<id>_input.jpg`
//!   (and the same under `validation/`, whose scene ids are >= 00980), `avr_image/<id>.png`,
//!   `imageset_shallow.npy`, `fluid_region_rock_labels/all/<id>.png.json`,
//!   `align_max_frame_*.json`. Clip ids are the first 11 characters of every name containing
//!   "mp4", as the official loaders list them.
//! - **CLAW** (`CLAW/`): `test/<scene>_input.jpg`, `test/<scene>.flo`, `test/<scene>.mp4`,
//!   `CLAW_align_*.json` beside `test/`; `avr_image/<scene>.png` once `slr prepare` wrote it.
//! - **Folder**: `<clip>/frames/*.png|jpg` (or the frames directly in `<clip>/`) and
//!   `<clip>/flow.npy` (`[2, H, W]` or `[1, 2, H, W]`, pixels per frame, forward); optional
//!   `avr_image/<clip>.png` (or `<clip>/background.png`) and `<clip>/rocks.png.json` (or a
//!   raster `<clip>/rocks.png`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Which layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DatasetKind {
    /// Holynski's `eulerian_data`.
    Holynski,
    /// The CLAW test set.
    Claw,
    /// Plain folders of frames with a `flow.npy`.
    Folder,
}

/// Which part of a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training clips.
    Train,
    /// Held-out clips (Holynski: `validation/`, ids >= 00980).
    Validation,
    /// Test scenes (CLAW).
    Test,
}

/// Where a clip's frames are.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Frames {
    /// A video file, decoded through ffmpeg.
    Video(PathBuf),
    /// Numbered images, in name order.
    Images(Vec<PathBuf>),
}

/// One clip of a dataset and the files that belong to it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Clip {
    /// Clip id (Holynski `<scene5>_<start5>`, CLAW scene name, folder name).
    pub id: String,
    /// Which split it belongs to.
    pub split: Split,
    /// Its frames.
    pub frames: Frames,
    /// Its average motion (`_motion.pth`, `.flo` or `flow.npy`).
    pub motion: PathBuf,
    /// The still input image, when the layout has one (`_input.jpg`).
    pub input: Option<PathBuf>,
    /// The averaged background (`avr_image/<id>.png`), when it exists.
    pub background: Option<PathBuf>,
    /// Rock polygons (`fluid_region_rock_labels/all/<id>.png.json`), when they exist.
    pub rocks: Option<PathBuf>,
    /// The evaluation's number of frames to integrate (`align*.json`), when listed.
    pub align: Option<u32>,
    /// Whether the clip is in the shallow/transparent list (`imageset_shallow.npy`).
    pub shallow: bool,
}

/// A dataset: its root, layout and clips.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The root folder.
    pub root: PathBuf,
    /// The layout.
    pub kind: DatasetKind,
    /// The clips, sorted by id.
    pub clips: Vec<Clip>,
}

fn layout_error(path: &Path, reason: impl Into<String>) -> Error {
    Error::Layout {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn list(dir: &Path) -> Result<Vec<String>> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| layout_error(dir, format!("cannot list: {e}")))?;
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    Ok(names)
}

/// Reads an `align*.json`: `{"<id>": frames, ...}`.
pub fn read_align(path: &Path) -> Result<BTreeMap<String, u32>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e.to_string()))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::file(path, format!("not an align file ({{\"id\": frames}}): {e}")))
}

/// The first `align*.json` in `dir`, if any.
fn find_align(dir: &Path, prefix: &str) -> Result<BTreeMap<String, u32>> {
    for name in list(dir)? {
        if name.starts_with(prefix) && name.ends_with(".json") {
            return read_align(&dir.join(name));
        }
    }
    Ok(BTreeMap::new())
}

/// Reads a numpy array of fixed-width unicode strings (`<U<n>`, 1-D), such as
/// `imageset_shallow.npy`.
pub fn read_string_list(path: &Path) -> Result<Vec<String>> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e.to_string()))?;
    parse_string_list(&bytes).map_err(|r| Error::file(path, r))
}

fn parse_string_list(bytes: &[u8]) -> std::result::Result<Vec<String>, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy file (bad magic)".into());
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => return Err("truncated or unsupported .npy header".into()),
    };
    let header = bytes
        .get(start..start + len)
        .ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(header).map_err(|_| "the .npy header is not text")?;
    let field = |k: &str| {
        header.find(&format!("'{k}'")).map(|p| {
            header[p + k.len() + 2..]
                .trim_start_matches([':', ' '])
                .to_string()
        })
    };
    let descr = field("descr").ok_or("no 'descr' in the header")?;
    let descr = descr.trim_start_matches('\'');
    let big = descr.starts_with('>');
    let width: usize = descr
        .trim_start_matches(['<', '>', '|', '='])
        .strip_prefix('U')
        .and_then(|r| r.split('\'').next())
        .and_then(|n| n.parse().ok())
        .ok_or(format!(
            "not a unicode string array (descr {})",
            descr.split('\'').next().unwrap_or("")
        ))?;
    if field("fortran_order").is_some_and(|f| f.starts_with("True")) {
        return Err("Fortran order is not supported".into());
    }
    let shape = field("shape").ok_or("no 'shape' in the header")?;
    let inner = shape
        .trim_start_matches('(')
        .split(')')
        .next()
        .unwrap_or("");
    let dims: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| "bad shape"))
        .collect::<std::result::Result<_, _>>()?;
    let count = match dims.as_slice() {
        [n] => *n,
        _ => return Err(format!("expected a 1-D list, shape {dims:?}")),
    };
    let data = &bytes[start + len..];
    if data.len() != count * width * 4 {
        return Err(format!(
            "{} data bytes for {count} strings of {width} characters",
            data.len()
        ));
    }
    Ok(data
        .chunks_exact(width * 4)
        .map(|s| {
            s.chunks_exact(4)
                .map(|c| {
                    if big {
                        u32::from_be_bytes([c[0], c[1], c[2], c[3]])
                    } else {
                        u32::from_le_bytes([c[0], c[1], c[2], c[3]])
                    }
                })
                .take_while(|&u| u != 0)
                .filter_map(char::from_u32)
                .collect()
        })
        .collect())
}

impl Dataset {
    /// Opens a dataset root in the given layout. `split` selects Holynski's train or
    /// validation clips (ignored for CLAW, which is all test, and folders, all train).
    pub fn open(kind: DatasetKind, root: &Path, split: Split) -> Result<Self> {
        if !root.is_dir() {
            return Err(layout_error(root, "no such folder"));
        }
        let clips = match kind {
            DatasetKind::Holynski => holynski(root, split)?,
            DatasetKind::Claw => claw(root)?,
            DatasetKind::Folder => folders(root)?,
        };
        if clips.is_empty() {
            return Err(layout_error(
                root,
                format!("no clip found in the {kind:?} layout"),
            ));
        }
        Ok(Self {
            root: root.to_path_buf(),
            kind,
            clips,
        })
    }

    /// Uses the averaged backgrounds that `slr prepare --out DIR` wrote (`DIR/avr_image/<id>.png`)
    /// for the clips that have one there.
    pub fn with_backgrounds(mut self, dir: &Path) -> Self {
        for c in &mut self.clips {
            let p = dir.join("avr_image").join(format!("{}.png", c.id));
            if p.is_file() {
                c.background = Some(p);
            }
        }
        self
    }

    /// The clip with id `id`.
    pub fn clip(&self, id: &str) -> Option<&Clip> {
        self.clips.iter().find(|c| c.id == id)
    }
}

fn holynski(root: &Path, split: Split) -> Result<Vec<Clip>> {
    let sub = match split {
        Split::Validation => "validation",
        _ => "train",
    };
    let dir = root.join(sub);
    if !dir.is_dir() {
        return Err(layout_error(
            root,
            format!("no {sub}/ folder (not a Holynski eulerian_data root)"),
        ));
    }
    let align = find_align(root, "align")?;
    let shallow = match root.join("imageset_shallow.npy") {
        p if p.is_file() => read_string_list(&p)?,
        _ => Vec::new(),
    };
    let mut ids: Vec<String> = list(&dir)?
        .into_iter()
        .filter(|n| n.contains("mp4"))
        .filter_map(|n| n.get(..11).map(str::to_string))
        .collect();
    ids.sort();
    ids.dedup();
    if split == Split::Validation {
        ids.retain(|id| id[..5].parse::<u32>().is_ok_and(|s| s >= 980));
    }
    Ok(ids
        .into_iter()
        .map(|id| {
            let opt = |p: PathBuf| p.is_file().then_some(p);
            Clip {
                frames: Frames::Video(dir.join(format!("{id}_gt.mp4"))),
                motion: dir.join(format!("{id}_motion.pth")),
                input: opt(dir.join(format!("{id}_input.jpg"))),
                background: opt(root.join("avr_image").join(format!("{id}.png"))),
                rocks: opt(root
                    .join("fluid_region_rock_labels/all")
                    .join(format!("{id}.png.json"))),
                align: align.get(&id).copied(),
                shallow: shallow.contains(&id),
                split: if split == Split::Validation {
                    Split::Validation
                } else {
                    Split::Train
                },
                id,
            }
        })
        .collect())
}

fn claw(root: &Path) -> Result<Vec<Clip>> {
    let dir = root.join("test");
    if !dir.is_dir() {
        return Err(layout_error(root, "no test/ folder (not a CLAW root)"));
    }
    let align = find_align(root, "CLAW_align")?;
    let opt = |p: PathBuf| p.is_file().then_some(p);
    Ok(list(&dir)?
        .into_iter()
        .filter_map(|n| n.strip_suffix("_input.jpg").map(str::to_string))
        .map(|scene| Clip {
            frames: Frames::Video(dir.join(format!("{scene}.mp4"))),
            motion: dir.join(format!("{scene}.flo")),
            input: Some(dir.join(format!("{scene}_input.jpg"))),
            background: opt(root.join("avr_image").join(format!("{scene}.png"))),
            rocks: None,
            align: align.get(&scene).copied(),
            shallow: false,
            split: Split::Test,
            id: scene,
        })
        .collect())
}

fn is_frame(name: &str) -> bool {
    let l = name.to_ascii_lowercase();
    l.ends_with(".png") || l.ends_with(".jpg") || l.ends_with(".jpeg")
}

fn folders(root: &Path) -> Result<Vec<Clip>> {
    let mut clips = Vec::new();
    for name in list(root)? {
        let dir = root.join(&name);
        if !dir.is_dir() || !dir.join("flow.npy").is_file() {
            continue;
        }
        let frames_dir = if dir.join("frames").is_dir() {
            dir.join("frames")
        } else {
            dir.clone()
        };
        let frames: Vec<PathBuf> = list(&frames_dir)?
            .into_iter()
            .filter(|n| is_frame(n))
            .map(|n| frames_dir.join(n))
            .collect();
        let opt = |p: PathBuf| p.is_file().then_some(p);
        clips.push(Clip {
            frames: Frames::Images(frames),
            motion: dir.join("flow.npy"),
            input: None,
            background: opt(root.join("avr_image").join(format!("{name}.png")))
                .or_else(|| opt(dir.join("background.png"))),
            rocks: opt(dir.join("rocks.png.json")).or_else(|| opt(dir.join("rocks.png"))),
            align: None,
            shallow: false,
            split: Split::Train,
            id: name,
        });
    }
    Ok(clips)
}
