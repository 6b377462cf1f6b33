//! What training needs from `slr prepare`: the averaged backgrounds and the index it wrote
//! (under the dataset root, or under `prepare --out DIR`), the clips it found broken, and a quick
//! check of the clips it never saw.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::prepare::Index;
use crate::{Clip, Dataset, Error, FrameSource, Result};

/// The fewest frames a clip can have: training draws `(s, t, e)` triplets
/// ([`crate::triplet`]).
pub const MIN_CLIP_FRAMES: usize = 3;

/// The indices `prepare` wrote in one folder (`index.json` and every shard's
/// `index-<i>-of-<n>.json`), merged: a clip good in one shard and failed in none is good.
#[derive(Clone, Debug, Default)]
pub struct PreparedIndex {
    /// The folder the indices and `avr_image/` are in.
    pub dir: PathBuf,
    /// The index files read.
    pub files: Vec<PathBuf>,
    /// The merged index.
    pub index: Index,
}

/// What [`Dataset::with_prepared`] and [`Dataset::check_clips`] left out, and why.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ClipCheck {
    /// Clips left out: id and the reason, naming the file.
    pub skipped: Vec<(String, String)>,
    /// Clips checked (headers and frame counts) because no index lists them.
    pub checked: usize,
}

impl ClipCheck {
    /// One line listing the skipped clips (at most `shown` reasons), for a warning.
    pub fn summary(&self, shown: usize) -> String {
        let mut s = format!("{} clip(s) left out:", self.skipped.len());
        for (id, why) in self.skipped.iter().take(shown) {
            s.push_str(&format!(" {id} ({why});"));
        }
        if self.skipped.len() > shown {
            s.push_str(&format!(" and {} more", self.skipped.len() - shown));
        }
        s.trim_end_matches(';').to_string()
    }
}

impl PreparedIndex {
    /// Whether `dir` holds an index of `slr prepare`.
    pub fn exists(dir: &Path) -> bool {
        !index_files(dir).is_empty()
    }

    /// Reads every index in `dir`. An error names the file; a folder without an index says
    /// how to make one.
    pub fn open(dir: &Path) -> Result<Self> {
        let files = index_files(dir);
        if files.is_empty() {
            return Err(Error::Layout {
                path: dir.to_path_buf(),
                reason: "holds no index.json of `slr prepare` (run `slr prepare --out` this folder first)"
                    .into(),
            });
        }
        let mut index = Index::default();
        for f in &files {
            let text = std::fs::read_to_string(f).map_err(|e| Error::file(f, e.to_string()))?;
            let part: Index = serde_json::from_str(&text)
                .map_err(|e| Error::file(f, format!("not an index of `slr prepare`: {e}")))?;
            if let (Some(a), Some(b)) = (index.dataset, part.dataset)
                && a != b
            {
                return Err(Error::file(
                    f,
                    format!("indexes a {b:?} dataset, the other index files here {a:?}"),
                ));
            }
            index.dataset = index.dataset.or(part.dataset);
            index.clips.extend(part.clips);
            index.failed.extend(part.failed);
        }
        let good: Vec<String> = index.clips.keys().cloned().collect();
        for id in good {
            index.failed.remove(&id);
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            files,
            index,
        })
    }
}

fn index_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n == "index.json" || (n.starts_with("index-") && n.ends_with(".json"))
            })
        })
        .collect();
    files.sort();
    files
}

/// The first check of a clip: its frames open (a video's header is probed and its frames
/// counted) and there are at least [`MIN_CLIP_FRAMES`].
pub fn check_clip_header(clip: &Clip) -> Result<FrameSource> {
    let source = FrameSource::open(clip)?;
    if source.len() < MIN_CLIP_FRAMES {
        let path = match &clip.frames {
            crate::Frames::Video(p) => p.clone(),
            crate::Frames::Images(p) => p
                .first()
                .and_then(|f| f.parent())
                .map_or_else(|| clip.motion.clone(), Path::to_path_buf),
        };
        return Err(Error::file(
            path,
            format!(
                "{} frame(s); a clip needs at least {MIN_CLIP_FRAMES}",
                source.len()
            ),
        ));
    }
    Ok(source)
}

/// What training checks of a clip no index lists, before its first iteration: the header and
/// frame count ([`check_clip_header`]), the motion and rock labels (read whole: they are small,
/// and a broken one would stop the run when first drawn) against the frame size, and the
/// averaged background's header. The frames themselves are not decoded.
pub fn check_clip_quickly(clip: &Clip) -> Result<()> {
    let source = check_clip_header(clip)?;
    let (w, h) = source.size();
    crate::clip_motion(clip, w, h)?;
    if let Some(bg) = &clip.background {
        let (bw, bh) = image::image_dimensions(bg).map_err(|e| Error::file(bg, e.to_string()))?;
        if (bw as usize, bh as usize) != (w, h) {
            return Err(Error::file(
                bg,
                format!("the background is {bw}x{bh}, the clip {w}x{h}"),
            ));
        }
    }
    Ok(())
}

impl Dataset {
    /// Uses what `slr prepare` wrote into `prepared` (the dataset root or its `--out`): each
    /// indexed clip's averaged background; the clips it marked as failed are left out (listed
    /// in the returned [`ClipCheck`]). Clips the index does not list are kept as they are (see
    /// [`Dataset::check_clips`]). An index of another layout is an error.
    pub fn with_prepared(mut self, prepared: &PreparedIndex) -> Result<(Self, ClipCheck)> {
        if let Some(kind) = prepared.index.dataset
            && kind != self.kind
        {
            return Err(Error::file(
                &prepared.files[0],
                format!(
                    "indexes a {kind:?} dataset, and this is {:?} ({})",
                    self.kind,
                    self.root.display()
                ),
            ));
        }
        let mut check = ClipCheck::default();
        let failed: &BTreeMap<String, String> = &prepared.index.failed;
        self.clips.retain(|c| match failed.get(&c.id) {
            Some(why) if !prepared.index.clips.contains_key(&c.id) => {
                check
                    .skipped
                    .push((c.id.clone(), format!("`slr prepare` failed: {why}")));
                false
            }
            _ => true,
        });
        for c in &mut self.clips {
            if let Some(e) = prepared.index.clips.get(&c.id) {
                let bg = prepared.dir.join(&e.background);
                if bg.is_file() {
                    c.background = Some(bg);
                }
            }
        }
        Ok((self, check))
    }

    /// Checks the clips not in `indexed` with [`check_clip_quickly`] and leaves out the bad
    /// ones; `on_clip(k, total)` reports progress. The returned [`ClipCheck`] lists them.
    pub fn check_clips(
        mut self,
        indexed: Option<&PreparedIndex>,
        mut on_clip: impl FnMut(usize, usize),
    ) -> (Self, ClipCheck) {
        let mut check = ClipCheck::default();
        let listed = |c: &Clip| indexed.is_some_and(|p| p.index.clips.contains_key(&c.id));
        let total = self.clips.iter().filter(|c| !listed(c)).count();
        let mut k = 0;
        self.clips.retain(|c| {
            if listed(c) {
                return true;
            }
            k += 1;
            check.checked += 1;
            let ok = match check_clip_quickly(c) {
                Ok(()) => true,
                Err(e) => {
                    check.skipped.push((c.id.clone(), e.to_string()));
                    false
                }
            };
            on_clip(k, total);
            ok
        });
        (self, check)
    }
}
