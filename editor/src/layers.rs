//! The scene's layer edits: objects inserted into the photo and replacement textures for the
//! background and fluid layers, decoded from the page's uploads and turned into the same
//! `sim::InsertedObject` and `infer::LayerEdits` that `slr animate --insert` and
//! `--replace-background` / `--replace-fluid` use.

use std::path::{Path, PathBuf};

use base64::Engine;
use serde::Deserialize;

use crate::ApiError;

/// The most objects a scene may hold.
pub const MAX_OBJECTS: usize = 16;

/// An object inserted into the photo: an image with transparency (a data URL), its top-left
/// corner at photo pixel `(x, y)`, scaled by `scale`.
#[derive(Clone, Debug, Deserialize)]
pub struct SceneObject {
    /// The image (PNG with alpha), as a data URL or plain base64.
    pub image: String,
    /// Left edge, photo pixels.
    pub x: f32,
    /// Top edge, photo pixels.
    pub y: f32,
    /// Scale of the image.
    #[serde(default = "one")]
    pub scale: f32,
}

fn one() -> f32 {
    1.0
}

/// A replacement texture: an image or a video (a data URL) and the mix `M` in [0, 1].
#[derive(Clone, Debug, Deserialize)]
pub struct SceneTexture {
    /// The file, as a data URL or plain base64.
    pub data: String,
    /// Its file name (the extension tells a video from an image).
    #[serde(default)]
    pub name: String,
    /// The mix `M`.
    pub mix: f32,
}

/// A decoded object, placed at any resolution by [`CheckedLayers::objects_at`].
#[derive(Clone, Debug)]
struct CheckedObject {
    image: image::DynamicImage,
    x: f32,
    y: f32,
    scale: f32,
}

/// A texture checked but not decoded (a video is decoded by the job that uses it).
#[derive(Clone, Debug)]
struct CheckedTexture {
    bytes: Vec<u8>,
    name: String,
    mix: f32,
}

/// The layer edits of a checked scene.
#[derive(Clone, Debug, Default)]
pub struct CheckedLayers {
    objects: Vec<CheckedObject>,
    background: Option<CheckedTexture>,
    fluid: Option<CheckedTexture>,
}

fn bad(msg: impl Into<String>) -> ApiError {
    ApiError::bad_request(msg)
}

/// The bytes of a data URL or plain base64; `what` names it in the error.
pub(crate) fn base64_bytes(data: &str, what: &str) -> Result<Vec<u8>, ApiError> {
    let b64 = data.split_once(";base64,").map(|(_, b)| b).unwrap_or(data);
    base64::engine::general_purpose::STANDARD
        .decode(b64.trim())
        .map_err(|e| bad(format!("{what}: not base64 ({e})")))
}

impl CheckedLayers {
    /// Checks the objects (decoded, with alpha, placed in the `width x height` photo) and the
    /// textures' mixes.
    pub fn check(
        objects: &[SceneObject],
        background: Option<&SceneTexture>,
        fluid: Option<&SceneTexture>,
        (width, height): (usize, usize),
    ) -> Result<Self, ApiError> {
        if objects.len() > MAX_OBJECTS {
            return Err(bad(format!(
                "{} objects: at most {MAX_OBJECTS} are allowed",
                objects.len()
            )));
        }
        let mut checked = Vec::new();
        for (i, o) in objects.iter().enumerate() {
            let what = format!("object {i}");
            if !(o.x.is_finite() && o.y.is_finite()) {
                return Err(bad(format!("{what}: x and y must be finite")));
            }
            let bytes = base64_bytes(&o.image, &what)?;
            let image = formats::image_io::decode(bytes, Path::new(&what))
                .map_err(|e| bad(e.to_string()))?;
            // Placed once at full size to check it as `slr animate --insert` does.
            sim::InsertedObject::from_image(
                Path::new(&what),
                image.clone(),
                (o.x.round() as i64, o.y.round() as i64),
                o.scale,
                (width, height),
            )
            .map_err(|e| bad(e.to_string()))?;
            checked.push(CheckedObject {
                image,
                x: o.x,
                y: o.y,
                scale: o.scale,
            });
        }
        let texture = |t: Option<&SceneTexture>, what: &str| -> Result<_, ApiError> {
            t.map(|t| {
                if !(0.0..=1.0).contains(&t.mix) {
                    return Err(bad(format!("{what} mix must be in [0, 1], got {}", t.mix)));
                }
                Ok(CheckedTexture {
                    bytes: base64_bytes(&t.data, what)?,
                    name: if t.name.is_empty() {
                        what.to_string()
                    } else {
                        t.name.clone()
                    },
                    mix: t.mix,
                })
            })
            .transpose()
        };
        Ok(Self {
            objects: checked,
            background: texture(background, "background texture")?,
            fluid: texture(fluid, "fluid texture")?,
        })
    }

    /// Whether a layer texture is given (it needs the network renderer).
    pub fn replaces(&self) -> bool {
        self.background.is_some() || self.fluid.is_some()
    }

    /// The objects placed on the photo resized by `k` to `width x height`.
    pub fn objects_at(
        &self,
        k: f64,
        width: usize,
        height: usize,
    ) -> Result<Vec<sim::InsertedObject>, String> {
        self.objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let at = (
                    ((o.x as f64 * k).round() as i64).min(width as i64 - 1),
                    ((o.y as f64 * k).round() as i64).min(height as i64 - 1),
                );
                sim::InsertedObject::from_image(
                    Path::new(&format!("object {i}")),
                    o.image.clone(),
                    at,
                    (o.scale as f64 * k) as f32,
                    (width, height),
                )
                .map_err(|e| e.to_string())
            })
            .collect()
    }

    /// The layer edits, textures decoded (a video's first `frames` frames through ffmpeg).
    pub fn edits(&self, frames: usize) -> Result<infer::LayerEdits, String> {
        let load = |t: &Option<CheckedTexture>, flag: &str| -> Result<_, String> {
            t.as_ref()
                .map(|t| {
                    let texture = load_texture(t, frames)?;
                    infer::Replacement::new(texture, t.mix, flag).map_err(|e| e.to_string())
                })
                .transpose()
        };
        Ok(infer::LayerEdits {
            background: load(&self.background, "background mix")?,
            fluid: load(&self.fluid, "fluid mix")?,
        })
    }
}

fn load_texture(t: &CheckedTexture, frames: usize) -> Result<infer::Texture, String> {
    if !infer::is_video(Path::new(&t.name)) {
        let img = formats::image_io::decode(t.bytes.clone(), Path::new(&t.name))
            .map_err(|e| e.to_string())?;
        return Ok(infer::Texture::image(
            Path::new(&t.name),
            &formats::image_io::rgb8(img),
        ));
    }
    // ffmpeg reads files: the upload goes to a private temporary file for the decode.
    static COUNT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let ext = Path::new(&t.name)
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("mp4");
    let tmp = std::env::temp_dir().join(format!(
        ".slr-edit-{}-{}.{ext}",
        std::process::id(),
        COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    std::fs::write(&tmp, &t.bytes).map_err(|e| format!("{}: {e}", tmp.display()))?;
    let texture = infer::Texture::load(&tmp, frames)
        .map_err(|e| e.to_string().replace(&tmp.display().to_string(), &t.name));
    let _ = std::fs::remove_file(&tmp);
    let mut texture = texture?;
    texture.path = PathBuf::from(&t.name);
    Ok(texture)
}
