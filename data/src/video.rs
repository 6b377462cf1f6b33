//! Videos through the `ffmpeg` and `ffprobe` executables: a subprocess streams raw RGB frames
//! (decode) or takes them on stdin (H.264 encode). Frame indices are decode order after the
//! container's edit list (`-fps_mode passthrough`: no frame is dropped or duplicated), exactly the
//! frames PyAV's `VideoReader` of the official code returns.

use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

use crate::{Error, Result};

const INSTALL_HINT: &str = "install ffmpeg (Debian/Ubuntu: apt-get install ffmpeg; macOS: brew install ffmpeg) or point SLR_FFMPEG / SLR_FFPROBE at the executables";

/// Finds an executable: the environment variable `var`, else `name` on `PATH`.
fn find_tool(name: &str, var: &str) -> Result<PathBuf> {
    if let Some(p) = std::env::var_os(var) {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(Error::ToolMissing {
                tool: name.into(),
                hint: format!("{var}={} is not a file; {INSTALL_HINT}", p.display()),
            })
        };
    }
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|paths| std::env::split_paths(&paths).collect::<Vec<_>>())
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .ok_or_else(|| Error::ToolMissing {
            tool: name.into(),
            hint: INSTALL_HINT.into(),
        })
}

/// The `ffmpeg` executable (`$SLR_FFMPEG`, else `PATH`).
pub fn ffmpeg() -> Result<PathBuf> {
    find_tool("ffmpeg", "SLR_FFMPEG")
}

/// The `ffprobe` executable (`$SLR_FFPROBE`, else `PATH`).
pub fn ffprobe() -> Result<PathBuf> {
    find_tool("ffprobe", "SLR_FFPROBE")
}

/// What `ffprobe` says about a video's first video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    /// Width in pixels (after the coded-size cropping).
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Number of decodable frames (counted by decoding).
    pub frames: usize,
    /// Frames per second (`r_frame_rate`).
    pub fps: f64,
}

/// An RGB frame, 8 bits per channel, row-major interleaved `[H, W, 3]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbFrame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `H * W * 3` bytes.
    pub data: Vec<u8>,
}

impl RgbFrame {
    /// As an `image` buffer.
    pub fn into_image(self) -> image::RgbImage {
        image::RgbImage::from_raw(self.width as u32, self.height as u32, self.data)
            .expect("H*W*3 bytes")
    }
}

/// A video file opened through ffprobe.
#[derive(Clone, Debug)]
pub struct Video {
    path: PathBuf,
    info: VideoInfo,
}

fn video_error(path: &Path, reason: impl Into<String>) -> Error {
    Error::Video {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// The last meaningful line of a tool's stderr, without ffmpeg's `[demuxer @ 0x...]` prefix.
fn last_line(stderr: &[u8]) -> String {
    let text = String::from_utf8_lossy(stderr);
    let line = text
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim();
    match line.strip_prefix('[').and_then(|l| l.split_once("] ")) {
        Some((_, rest)) => rest.to_string(),
        None => line.to_string(),
    }
}

impl Video {
    /// Opens a video and counts its frames by decoding it once (exact, also for files with
    /// B-frames and edit lists). A file whose header promises more frames than can be decoded
    /// (a truncated download) is an error.
    pub fn open(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(video_error(path, "no such file"));
        }
        let out = Command::new(ffprobe()?)
            .args([
                "-v",
                "error",
                "-select_streams",
                "v:0",
                "-count_frames",
                "-show_entries",
            ])
            .arg("stream=width,height,nb_frames,nb_read_frames,r_frame_rate")
            .args(["-of", "default=noprint_wrappers=1"])
            .arg(path)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| video_error(path, format!("cannot run ffprobe: {e}")))?;
        if !out.status.success() {
            return Err(video_error(
                path,
                format!("not a readable video ({})", last_line(&out.stderr)),
            ));
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let field = |k: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(k).and_then(|r| r.strip_prefix('=')))
                .map(str::trim)
        };
        let num = |k: &str| field(k).and_then(|v| v.parse::<usize>().ok());
        let (Some(width), Some(height)) = (num("width"), num("height")) else {
            return Err(video_error(path, "no video stream"));
        };
        let frames = num("nb_read_frames").unwrap_or(0);
        if frames == 0 {
            return Err(video_error(
                path,
                format!("no decodable frame ({})", last_line(&out.stderr)),
            ));
        }
        if let Some(promised) = num("nb_frames").filter(|&n| n > frames) {
            return Err(video_error(
                path,
                format!(
                    "truncated or damaged: the header lists {promised} frames but only {frames} decode ({})",
                    last_line(&out.stderr)
                ),
            ));
        }
        let fps = field("r_frame_rate")
            .and_then(|r| {
                let (a, b) = r.split_once('/').unwrap_or((r, "1"));
                Some(a.parse::<f64>().ok()? / b.parse::<f64>().ok()?)
            })
            .filter(|f| f.is_finite() && *f > 0.0)
            .unwrap_or(30.0);
        Ok(Self {
            path: path.to_path_buf(),
            info: VideoInfo {
                width,
                height,
                frames,
                fps,
            },
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Size, frame count and rate.
    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// Streams every frame in order (one frame in memory at a time).
    pub fn frames(&self) -> Result<FrameStream> {
        FrameStream::spawn(self)
    }

    /// The frames with the given indices (any order, repeats allowed), decoding from the start up
    /// to the largest one and keeping only those: memory holds the requested frames only.
    pub fn read_frames(&self, indices: &[usize]) -> Result<Vec<RgbFrame>> {
        let Some(&last) = indices.iter().max() else {
            return Ok(Vec::new());
        };
        if last >= self.info.frames {
            return Err(video_error(
                &self.path,
                format!(
                    "frame {last} requested, the video has {} frames",
                    self.info.frames
                ),
            ));
        }
        let mut wanted: Vec<usize> = indices.to_vec();
        wanted.sort_unstable();
        wanted.dedup();
        let mut kept = std::collections::BTreeMap::new();
        let mut stream = self.frames()?;
        for i in 0..=last {
            let frame = stream
                .next()
                .ok_or_else(|| video_error(&self.path, format!("ended at frame {i}")))??;
            if wanted.binary_search(&i).is_ok() {
                kept.insert(i, frame);
            }
        }
        Ok(indices.iter().map(|i| kept[i].clone()).collect())
    }
}

/// Frames of a video from an ffmpeg subprocess, in order; dropping it stops the decoder.
pub struct FrameStream {
    child: Child,
    reader: BufReader<std::process::ChildStdout>,
    path: PathBuf,
    width: usize,
    height: usize,
    next: usize,
    total: usize,
}

impl FrameStream {
    fn spawn(video: &Video) -> Result<Self> {
        let mut child = Command::new(ffmpeg()?)
            .args(["-nostdin", "-v", "error", "-i"])
            .arg(&video.path)
            .args([
                "-map",
                "0:v:0",
                "-fps_mode",
                "passthrough",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
                "-",
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| video_error(&video.path, format!("cannot run ffmpeg: {e}")))?;
        let stdout = child.stdout.take().expect("piped");
        Ok(Self {
            child,
            reader: BufReader::with_capacity(1 << 20, stdout),
            path: video.path.clone(),
            width: video.info.width,
            height: video.info.height,
            next: 0,
            total: video.info.frames,
        })
    }
}

impl Iterator for FrameStream {
    type Item = Result<RgbFrame>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.total {
            return None;
        }
        let mut data = vec![0u8; self.width * self.height * 3];
        if let Err(e) = self.reader.read_exact(&mut data) {
            self.next = self.total;
            return Some(Err(video_error(
                &self.path,
                format!("decoding stopped before frame {}: {e}", self.next),
            )));
        }
        self.next += 1;
        Some(Ok(RgbFrame {
            width: self.width,
            height: self.height,
            data,
        }))
    }
}

impl Drop for FrameStream {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// An H.264 (yuv420p) mp4 written by an ffmpeg subprocess fed with RGB frames. The file appears
/// under its name only when [`finish`](Self::finish) succeeds (written to a temporary name,
/// then renamed). Odd sizes are padded by one pixel, as yuv420p needs even sizes.
pub struct VideoWriter {
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    tmp: PathBuf,
    path: PathBuf,
    width: usize,
    height: usize,
}

impl VideoWriter {
    /// Starts the encoder for `width x height` frames at `fps`.
    pub fn create(path: &Path, width: usize, height: usize, fps: f64) -> Result<Self> {
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "video.mp4".into());
        let tmp = dir.join(format!(".{name}.tmp{}.mp4", std::process::id()));
        let child = Command::new(ffmpeg()?)
            .args([
                "-nostdin", "-y", "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s",
            ])
            .arg(format!("{width}x{height}"))
            .arg("-r")
            .arg(format!("{fps}"))
            .args([
                "-i",
                "-",
                "-vf",
                "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                "-c:v",
                "libx264",
                "-pix_fmt",
                "yuv420p",
            ])
            // Constant quality without x264's macroblock tree: with it, the one I-frame (frame 0
            // of a loop) came out much closer to the render than the rest (mean error 5.8
            // against 7.0 on a lake scene) and the loop visibly popped at N-1 -> 0 (that step
            // 1.53x the mean step, the render's own 1.31x); without it the frames' errors are
            // even (5.1 and 5.4) and the step 1.38x, for a ~1.4x larger file (docs/seam/).
            .args(["-crf", "18", "-x264-params", "mbtree=0"])
            .args(["-movflags", "+faststart", "-f", "mp4"])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| video_error(path, format!("cannot run ffmpeg: {e}")))?;
        let mut child = child;
        let stdin = child.stdin.take();
        Ok(Self {
            child: Some(child),
            stdin,
            tmp,
            path: path.to_path_buf(),
            width,
            height,
        })
    }

    /// Appends one frame, `[H, W, 3]` RGB bytes.
    pub fn write(&mut self, rgb: &[u8]) -> Result<()> {
        if rgb.len() != self.width * self.height * 3 {
            return Err(video_error(
                &self.path,
                format!(
                    "frame of {} bytes, expected {}",
                    rgb.len(),
                    self.width * self.height * 3
                ),
            ));
        }
        let stdin = self.stdin.as_mut().expect("open until finish");
        stdin
            .write_all(rgb)
            .map_err(|e| video_error(&self.path, format!("ffmpeg stopped taking frames: {e}")))
    }

    /// Closes the stream, waits for ffmpeg and moves the file into place.
    pub fn finish(mut self) -> Result<()> {
        drop(self.stdin.take());
        let child = self.child.take().expect("running until finish");
        let out = child
            .wait_with_output()
            .map_err(|e| video_error(&self.path, format!("ffmpeg: {e}")))?;
        if !out.status.success() {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(video_error(
                &self.path,
                format!("ffmpeg failed: {}", last_line(&out.stderr)),
            ));
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| video_error(&self.path, e.to_string()))
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        let _ = std::fs::remove_file(&self.tmp);
    }
}
