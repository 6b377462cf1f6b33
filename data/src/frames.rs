//! Reading a clip's frames (a video through ffmpeg, or numbered images in pure Rust) and its
//! averaged background.

use std::path::{Path, PathBuf};

use image::RgbImage;

use crate::{Clip, Error, Frames, Result, Video};

/// An opened frame source.
#[derive(Clone, Debug)]
pub enum FrameSource {
    /// A video.
    Video(Video),
    /// Images, all of the same size.
    Images {
        /// The files, in order.
        paths: Vec<PathBuf>,
        /// Width of every frame.
        width: usize,
        /// Height of every frame.
        height: usize,
    },
}

/// Reads an RGB image (PNG/JPEG), naming the file in any error.
pub fn read_image(path: &Path) -> Result<RgbImage> {
    formats::image_io::open_rgb(path).map_err(|e| Error::file(path, e.reason()))
}

impl FrameSource {
    /// Opens the frames of a clip (a video is probed and its frames counted).
    pub fn open(clip: &Clip) -> Result<Self> {
        match &clip.frames {
            Frames::Video(p) => Ok(Self::Video(Video::open(p)?)),
            Frames::Images(paths) => {
                let first = paths.first().ok_or_else(|| Error::Layout {
                    path: clip.motion.parent().unwrap_or(Path::new(".")).to_path_buf(),
                    reason: "no frame images".into(),
                })?;
                let (w, h) = image::image_dimensions(first)
                    .map_err(|e| Error::file(first, e.to_string()))?;
                Ok(Self::Images {
                    paths: paths.clone(),
                    width: w as usize,
                    height: h as usize,
                })
            }
        }
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        match self {
            Self::Video(v) => v.info().frames,
            Self::Images { paths, .. } => paths.len(),
        }
    }

    /// Whether there is no frame.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        match self {
            Self::Video(v) => (v.info().width, v.info().height),
            Self::Images { width, height, .. } => (*width, *height),
        }
    }

    /// The frames with these indices, in the order asked.
    pub fn read(&self, indices: &[usize]) -> Result<Vec<RgbImage>> {
        match self {
            Self::Video(v) => Ok(v
                .read_frames(indices)?
                .into_iter()
                .map(|f| f.into_image())
                .collect()),
            Self::Images {
                paths,
                width,
                height,
            } => indices
                .iter()
                .map(|&i| {
                    let p = paths.get(i).ok_or_else(|| {
                        Error::file(&paths[0], format!("frame {i} of {}", paths.len()))
                    })?;
                    let img = read_image(p)?;
                    if (img.width() as usize, img.height() as usize) != (*width, *height) {
                        return Err(Error::file(
                            p,
                            format!(
                                "is {}x{}, the first frame {width}x{height}",
                                img.width(),
                                img.height()
                            ),
                        ));
                    }
                    Ok(img)
                })
                .collect(),
        }
    }

    /// Calls `f` on every frame in order (one frame in memory at a time).
    pub fn for_each(&self, mut f: impl FnMut(usize, &RgbImage)) -> Result<()> {
        match self {
            Self::Video(v) => {
                for (i, frame) in v.frames()?.enumerate() {
                    f(i, &frame?.into_image());
                }
            }
            Self::Images { paths, .. } => {
                for i in 0..paths.len() {
                    let img = self.read(&[i])?.pop().expect("one frame");
                    f(i, &img);
                }
            }
        }
        Ok(())
    }

    /// The mean of all frames, `[H, W, 3]` f32 in 0..255, with the official arithmetic
    /// (`data/average_gt_video.py`: an f32 sum of the frames, then `/ N` in f32).
    pub fn mean(&self) -> Result<Vec<f32>> {
        let (w, h) = self.size();
        let mut sum = vec![0f32; w * h * 3];
        self.for_each(|_, img| {
            for (s, &v) in sum.iter_mut().zip(img.as_raw()) {
                *s += v as f32;
            }
        })?;
        let n = self.len() as f32;
        Ok(sum.into_iter().map(|s| s / n).collect())
    }
}

/// The averaged background as the official script saves it: the mean truncated to 8 bits
/// (`astype(uint8)`).
pub fn mean_image(mean: &[f32], width: usize, height: usize) -> RgbImage {
    RgbImage::from_raw(
        width as u32,
        height as u32,
        mean.iter().map(|&v| v.clamp(0.0, 255.0) as u8).collect(),
    )
    .expect("H*W*3 values")
}
