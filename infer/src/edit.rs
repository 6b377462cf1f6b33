//! Editing the layers of a two-layer network (the paper's section 5, "replace textures to
//! different layers to create different scenes"): the background layer mixed with a new image,
//! the fluid layer with a new image or a looping video, then composited as usual.
//!
//! With mix `M`, `I_b' = (1 - M) I_b + M new` and `I_f'(t) = (1 - M) I_f(t) + M new(t)`, at the
//! working size W; the frame is the official composite of the edited layers,
//! `(a_f I_f' + a_b I_b') / max(a_f + a_b, 1e-8)`, which is `A I_f' + (1 - A) I_b'` with the
//! composite alpha `A = a_f / max(a_f + a_b, 1e-8)` wherever `a_f + a_b >= 1e-8`. A video texture
//! gives frame `t` its frame `t mod L` (L its length): the loop stays seamless when L divides N;
//! otherwise the texture jumps back to its frame 0 where the loop closes.

use std::path::{Path, PathBuf};

use crate::{Error, Result, Still};

/// A replacement texture: one image, or the frames of a video.
#[derive(Clone, Debug)]
pub struct Texture {
    /// The file.
    pub path: PathBuf,
    /// Its frames (one for an image), at the file's size.
    pub frames: Vec<Still>,
    /// The video's length L in frames (1 for an image).
    pub length: usize,
}

/// Whether `path` names a video (by its extension): what [`Texture::load`] decodes through
/// ffmpeg.
pub fn is_video(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .is_some_and(|e| ["mp4", "mov", "webm", "mkv", "avi", "m4v", "gif"].contains(&e.as_str()))
}

impl Texture {
    /// A still texture from an image already decoded; `path` names it.
    pub fn image(path: &Path, image: &image::RgbImage) -> Self {
        Self {
            path: path.to_path_buf(),
            frames: vec![Still::from_image(image)],
            length: 1,
        }
    }

    /// Loads an image (PNG, JPEG, or a float `.npy` `[3, H, W]` as `slr animate --image`
    /// takes), or the first `frames` frames of a video (fewer if it is shorter: frame `t` of
    /// the loop uses frame `t mod L`).
    pub fn load(path: &Path, frames: usize) -> Result<Self> {
        if !is_video(path) {
            return Ok(Self {
                path: path.to_path_buf(),
                frames: vec![Still::load(path)?],
                length: 1,
            });
        }
        let video = data::Video::open(path)?;
        let length = video.info().frames;
        if length == 0 {
            return Err(Error::Options(format!(
                "{}: the video has no frame",
                path.display()
            )));
        }
        let wanted: Vec<usize> = (0..frames.max(1).min(length)).collect();
        let decoded = video.read_frames(&wanted)?;
        Ok(Self {
            path: path.to_path_buf(),
            frames: decoded
                .into_iter()
                .map(|f| Still::from_image(&f.into_image()))
                .collect(),
            length,
        })
    }

    /// The frame of the texture for frame `t` of the loop.
    pub fn at(&self, t: usize) -> &Still {
        &self.frames[(t % self.length) % self.frames.len()]
    }
}

/// The default mix of a replaced background layer (the paper's layer-replacement figure:
/// 0.25 x the original + 0.75 x the new image).
pub const DEFAULT_BACKGROUND_MIX: f32 = 0.75;

/// The default mix of a replaced fluid layer (the paper's figure: 0.5 x 0.5).
pub const DEFAULT_FLUID_MIX: f32 = 0.5;

/// One replaced layer: the texture and how much of it, `M` in [0, 1].
#[derive(Clone, Debug)]
pub struct Replacement {
    /// The new texture.
    pub texture: Texture,
    /// The mix `M`.
    pub mix: f32,
}

impl Replacement {
    /// A replacement; `flag` names the mix option in the error for an `M` outside [0, 1].
    pub fn new(texture: Texture, mix: f32, flag: &str) -> Result<Self> {
        if !(0.0..=1.0).contains(&mix) {
            return Err(Error::Options(format!(
                "{flag} must be in [0, 1], got {mix}"
            )));
        }
        Ok(Self { texture, mix })
    }
}

/// The layer edits of an animation (none by default).
#[derive(Clone, Debug, Default)]
pub struct LayerEdits {
    /// The background layer's replacement (`--replace-background`, `--background-mix`).
    pub background: Option<Replacement>,
    /// The fluid layer's replacement (`--replace-fluid`, `--fluid-mix`).
    pub fluid: Option<Replacement>,
}

impl LayerEdits {
    /// Whether any layer is edited (a mix of 0 edits nothing: the plain run, bit for bit).
    pub fn any(&self) -> bool {
        self.background.as_ref().is_some_and(|r| r.mix > 0.0)
            || self.fluid.as_ref().is_some_and(|r| r.mix > 0.0)
    }

    /// Whether any replacement is given at all (even with mix 0).
    pub fn given(&self) -> bool {
        self.background.is_some() || self.fluid.is_some()
    }

    /// The video textures whose length does not divide `n`: their loop point jumps.
    pub fn seams(&self, n: usize) -> Vec<(&Path, usize)> {
        [&self.background, &self.fluid]
            .into_iter()
            .flatten()
            .filter(|r| r.texture.length > 1 && !n.is_multiple_of(r.texture.length))
            .map(|r| (r.texture.path.as_path(), r.texture.length))
            .collect()
    }
}
