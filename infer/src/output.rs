//! Where animation frames go: `npy` (float32 `[N, C, H, W]` in [0, 1], unquantised), a folder of
//! PNGs (`%06d.png`, as the official test script names them), an animated GIF (pure Rust), or an
//! H.264 mp4 (ffmpeg). Every writer builds its output under a temporary name and moves it into
//! place when it finishes, so an interrupted run never leaves a half-written file.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Output formats of `slr animate`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// H.264 mp4 through ffmpeg.
    Mp4,
    /// Animated GIF, looping forever.
    Gif,
    /// A folder of PNG frames.
    Png,
    /// float32 `[N, C, H, W]` in [0, 1].
    Npy,
}

impl Format {
    /// From a path's extension (`.mp4`, `.gif`, `.npy`; anything else is a PNG folder).
    pub fn from_path(path: &Path) -> Self {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("mp4") => Self::Mp4,
            Some("gif") => Self::Gif,
            Some("npy") => Self::Npy,
            _ => Self::Png,
        }
    }

    /// The extension (none for PNG folders).
    pub fn extension(self) -> &'static str {
        match self {
            Self::Mp4 => "mp4",
            Self::Gif => "gif",
            Self::Npy => "npy",
            Self::Png => "",
        }
    }
}

/// Planar `[3, H, W]` (or `[1, H, W]`, replicated) in [0, 1] to an 8-bit image (rounded, saturated).
pub fn planar_to_image(planar: &[f32], width: usize, height: usize) -> image::RgbImage {
    let plane = width * height;
    let channels = planar.len() / plane.max(1);
    let q = |v: f32| (v * 255.0).round().clamp(0.0, 255.0) as u8;
    image::RgbImage::from_fn(width as u32, height as u32, |x, y| {
        let i = y as usize * width + x as usize;
        let c = |k: usize| q(planar[k.min(channels - 1) * plane + i]);
        image::Rgb([c(0), c(1), c(2)])
    })
}

/// A sequence of frames being written.
pub struct FrameWriter {
    path: PathBuf,
    tmp: PathBuf,
    width: usize,
    height: usize,
    channels: usize,
    frames: usize,
    count: usize,
    /// `None` once finished (what is left for `Drop` to clean up).
    kind: Option<Kind>,
    scaled: Option<(u32, u32)>,
}

enum Kind {
    Npy(BufWriter<std::fs::File>),
    Png,
    /// The encoder, the frame rate, the file.
    Gif(
        Box<image::codecs::gif::GifEncoder<BufWriter<Recorded>>>,
        f64,
        Recorded,
    ),
    Mp4(Box<data::VideoWriter>),
}

/// A file that keeps its first write error: the GIF encoder writes its trailer and flushes in
/// its `Drop`, where an error (a full disk) would otherwise be lost and a truncated GIF renamed
/// into place.
struct Recorded {
    file: std::fs::File,
    error: std::sync::Arc<std::sync::Mutex<Option<String>>>,
}

impl Recorded {
    fn new(file: std::fs::File) -> std::io::Result<Self> {
        Ok(Self {
            file,
            error: Default::default(),
        })
    }

    /// A second handle on the same file and error (to check and sync after the encoder is gone).
    fn handle(&self) -> std::io::Result<Self> {
        Ok(Self {
            file: self.file.try_clone()?,
            error: self.error.clone(),
        })
    }

    fn keep<T>(&self, r: std::io::Result<T>) -> std::io::Result<T> {
        if let Err(e) = &r {
            let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }
        r
    }
}

impl Write for Recorded {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let r = self.file.write(buf);
        self.keep(r)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let r = self.file.flush();
        self.keep(r)
    }
}

fn io_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

impl FrameWriter {
    /// Starts writing `frames` frames of `channels` (1 or 3) x `height` x `width` to `path`.
    pub fn create(
        path: &Path,
        format: Format,
        width: usize,
        height: usize,
        channels: usize,
        frames: usize,
        fps: f64,
    ) -> Result<Self> {
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(io_error(
                path,
                format!("the folder {} does not exist", dir.display()),
            ));
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
        let kind = match format {
            Format::Npy => {
                let mut f =
                    BufWriter::new(std::fs::File::create(&tmp).map_err(|e| io_error(path, e))?);
                let header = formats::npy::npy_header(&[frames, channels, height, width]);
                f.write_all(&header).map_err(|e| io_error(path, e))?;
                Kind::Npy(f)
            }
            Format::Png => {
                if tmp.exists() {
                    std::fs::remove_dir_all(&tmp).map_err(|e| io_error(path, e))?;
                }
                std::fs::create_dir(&tmp).map_err(|e| io_error(path, e))?;
                Kind::Png
            }
            Format::Gif => {
                let file =
                    Recorded::new(std::fs::File::create(&tmp).map_err(|e| io_error(path, e))?)
                        .map_err(|e| io_error(path, e))?;
                let check = file.handle().map_err(|e| io_error(path, e))?;
                let mut enc =
                    image::codecs::gif::GifEncoder::new_with_speed(BufWriter::new(file), 10);
                enc.set_repeat(image::codecs::gif::Repeat::Infinite)
                    .map_err(|e| io_error(path, e))?;
                Kind::Gif(Box::new(enc), fps, check)
            }
            Format::Mp4 => Kind::Mp4(Box::new(
                data::VideoWriter::create(&tmp, width, height, fps).map_err(|e| match e {
                    data::Error::ToolMissing { .. } => Error::Data(e),
                    other => io_error(path, other),
                })?,
            )),
        };
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            width,
            height,
            channels,
            frames,
            count: 0,
            kind: Some(kind),
            scaled: None,
        })
    }

    /// GIF only: encode the frames at `width` pixels wide (aspect kept, bilinear), e.g. to keep a
    /// large animation's GIF small.
    pub fn gif_width(mut self, width: u32) -> Self {
        if matches!(self.kind, Some(Kind::Gif(..))) && (width as usize) < self.width {
            let height =
                ((self.height as f64 * width as f64 / self.width as f64).round() as u32).max(1);
            self.scaled = Some((width, height));
        }
        self
    }

    /// Appends one frame, planar `[channels, H, W]` in [0, 1].
    pub fn write(&mut self, planar: &[f32]) -> Result<()> {
        assert_eq!(
            planar.len(),
            self.channels * self.width * self.height,
            "frame size"
        );
        let path = self.path.clone();
        // A NaN would be written as is to npy and as black to the 8-bit formats: never silently.
        if let Some(i) = planar.iter().position(|v| !v.is_finite()) {
            let plane = self.width * self.height;
            return Err(io_error(
                &path,
                format!(
                    "frame {} has a non-finite value {} at pixel ({}, {})",
                    self.count,
                    planar[i],
                    i % plane % self.width,
                    i % plane / self.width
                ),
            ));
        }
        let Some(kind) = &mut self.kind else {
            return Err(io_error(&path, "the writer has finished"));
        };
        match kind {
            Kind::Npy(f) => {
                let bytes: Vec<u8> = planar.iter().flat_map(|v| v.to_le_bytes()).collect();
                f.write_all(&bytes).map_err(|e| io_error(&path, e))?;
            }
            Kind::Png => {
                let img = planar_to_image(planar, self.width, self.height);
                let file = self.tmp.join(format!("{:06}.png", self.count));
                // Inside the temporary folder, which is swapped in whole when it is complete.
                img.save(&file).map_err(|e| io_error(&path, e))?;
            }
            Kind::Gif(enc, fps, _) => {
                let mut img = image::DynamicImage::ImageRgb8(planar_to_image(
                    planar,
                    self.width,
                    self.height,
                ));
                if let Some((w, h)) = self.scaled {
                    img = img.resize_exact(w, h, image::imageops::FilterType::Triangle);
                }
                let rgba = img.to_rgba8();
                let frame = image::Frame::from_parts(
                    rgba,
                    0,
                    0,
                    image::Delay::from_numer_denom_ms(10 * gif_delay_cs(self.count, *fps), 1),
                );
                enc.encode_frame(frame).map_err(|e| io_error(&path, e))?;
            }
            Kind::Mp4(w) => {
                let img = planar_to_image(planar, self.width, self.height);
                w.write(img.as_raw()).map_err(|e| io_error(&path, e))?;
            }
        }
        self.count += 1;
        Ok(())
    }

    /// Finishes the file, flushes it to the disk and moves it into place (a PNG folder is
    /// swapped in whole). On any error the temporary output is removed.
    pub fn finish(mut self) -> Result<PathBuf> {
        if self.count != self.frames {
            return Err(io_error(
                &self.path,
                format!("{} frames written, {} announced", self.count, self.frames),
            ));
        }
        let path = self.path.clone();
        let Some(kind) = self.kind.take() else {
            return Err(io_error(&path, "the writer has finished"));
        };
        // From here on `Drop` removes the temporary output if anything fails.
        match kind {
            Kind::Npy(mut f) => {
                f.flush().map_err(|e| io_error(&path, e))?;
                let file = f.into_inner().map_err(|e| io_error(&path, e))?;
                file.sync_all().map_err(|e| io_error(&path, e))?;
            }
            Kind::Png => {
                formats::atomic::sync_tree(&self.tmp).map_err(|e| io_error(&path, e))?;
                formats::atomic::replace_dir(&self.tmp, &path)
                    .map_err(|e| io_error(&path, e.reason()))?;
                return Ok(path);
            }
            Kind::Gif(enc, _, check) => {
                drop(enc);
                if let Some(e) = check.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
                    return Err(io_error(&path, e));
                }
                check.file.sync_all().map_err(|e| io_error(&path, e))?;
            }
            Kind::Mp4(w) => w.finish().map_err(|e| io_error(&path, e))?,
        }
        std::fs::rename(&self.tmp, &path).map_err(|e| io_error(&path, e))?;
        Ok(path)
    }
}

impl Drop for FrameWriter {
    /// An unfinished or failed output leaves no temporary file or folder behind.
    fn drop(&mut self) {
        drop(self.kind.take());
        if self.tmp.is_dir() {
            let _ = std::fs::remove_dir_all(&self.tmp);
        } else if self.tmp.exists() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_non_finite_frame_is_refused_and_a_failed_writer_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("slr-output-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for format in [Format::Npy, Format::Png, Format::Gif] {
            let path = dir.join(format!("out.{}", format.extension()));
            let mut w = FrameWriter::create(&path, format, 4, 3, 3, 2, 30.0).unwrap();
            w.write(&[0.5; 36]).unwrap();
            let mut bad = vec![0.5f32; 36];
            bad[13] = f32::NAN;
            let e = w.write(&bad).unwrap_err().to_string();
            assert!(e.contains("non-finite") && e.contains("frame 1"), "{e}");
            drop(w);
            assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "{format:?}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// Frames per second of mp4 and GIF output unless the user says otherwise (`--fps`).
pub const DEFAULT_FPS: f64 = 30.0;

/// The delay of GIF frame `k` at `fps`, in centiseconds (GIF's unit): the rounding is carried
/// from frame to frame, so that frame `k` ends at `round((k + 1) 100 / fps)` cs (at 30 fps 3, 4,
/// 3, 3, 4, 3, ... cs: a 60-frame loop lasts 2.00 s, as the mp4, not 1.80 s). At least 2 cs:
/// browsers show shorter delays as 10 cs.
pub fn gif_delay_cs(k: usize, fps: f64) -> u32 {
    let end = |k: usize| (k as f64 * 100.0 / fps).round() as i64;
    (end(k + 1) - end(k)).max(2) as u32
}

#[cfg(test)]
mod gif_timing {
    use super::gif_delay_cs;

    #[test]
    fn gif_delays_keep_the_loop_s_duration() {
        let total = |n: usize, fps: f64| (0..n).map(|k| gif_delay_cs(k, fps)).sum::<u32>();
        // 60 frames at 30 fps last 2 s, as the mp4 (3-cs delays made it 1.8 s).
        assert_eq!(total(60, 30.0), 200);
        assert_eq!(
            (0..6).map(|k| gif_delay_cs(k, 30.0)).collect::<Vec<_>>(),
            [3, 4, 3, 3, 4, 3]
        );
        assert_eq!(total(24, 24.0), 100);
        assert_eq!(total(50, 25.0), 200);
        // Faster than 50 fps cannot be shown: 2 cs at least (browsers slow 0 and 1 cs to 10).
        assert!((0..10).all(|k| gif_delay_cs(k, 100.0) == 2));
    }
}
