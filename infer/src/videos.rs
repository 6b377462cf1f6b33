//! Turning a user's own videos into training data (`slr prepare --dataset videos`): each
//! video becomes a clip of the `folder` layout, its frames and, as the paper's pseudo ground
//! truth, `flow.npy`, the mean RAFT flow over the first frame pairs.
//!
//! What is averaged: the forward flows `F_k = RAFT(frame k -> frame k + 1)` for
//! `k = 0 .. min(window, n - 1) - 1`, each at the frames' size in pixels per frame, averaged
//! per pixel (an Eulerian mean: every `F_k` is read at the same pixel, as the paper's "dense
//! optical flow estimation network applied to each video, averaged with a window of 30
//! frames").
//!
//! A clip is written into a temporary folder and renamed into place when complete, so a
//! folder under its own name is a finished clip: a second run skips it, and a killed run
//! leaves nothing half-written. A video that does not decode or has fewer than two frames is
//! reported and skipped.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use model::flow::Raft;
use sim::MotionField;

use crate::{Error, Result, estimate_flow};

/// File extensions taken as videos.
pub const VIDEO_EXTENSIONS: [&str; 8] = ["mp4", "mov", "avi", "mkv", "webm", "m4v", "mpg", "mpeg"];

/// The paper's averaging window, frame pairs.
pub const DEFAULT_FLOW_WINDOW: usize = 30;

/// Options of [`prepare_videos`].
#[derive(Clone, Debug)]
pub struct VideoOptions {
    /// Resize the frames so the shorter side is this many pixels (aspect kept, each side
    /// even); `None` keeps the video's size.
    pub size: Option<usize>,
    /// Frame pairs averaged into `flow.npy`.
    pub flow_window: usize,
    /// RAFT's flow updates.
    pub iters: usize,
    /// Frames written per clip (the first ones); `None` = all.
    pub max_frames: Option<usize>,
    /// Process video `k` only if `k % n == i` (`(i, n)`, 0-based).
    pub shard: (usize, usize),
}

impl Default for VideoOptions {
    fn default() -> Self {
        Self {
            size: None,
            flow_window: DEFAULT_FLOW_WINDOW,
            iters: model::flow::DEFAULT_ITERS,
            max_frames: None,
            shard: (0, 1),
        }
    }
}

/// What happened to one video.
#[derive(Debug)]
pub enum VideoOutcome {
    /// Written now.
    Done {
        /// Frames written.
        frames: usize,
        /// Frame pairs averaged.
        pairs: usize,
    },
    /// Its clip folder already exists.
    Skipped,
    /// Could not be used (the reason names the file).
    Failed(Error),
}

/// Progress of [`prepare_videos`].
#[derive(Debug)]
pub enum VideoEvent<'a> {
    /// Video `k` of `total` (this shard's) starts: `id`, and the frames it will write.
    Start {
        /// Index in the shard.
        k: usize,
        /// Videos in the shard.
        total: usize,
        /// The clip id (the file's stem).
        id: &'a str,
        /// Frames to write.
        frames: usize,
    },
    /// A frame of the current video was written (and its flow estimated, inside the window).
    Frame(usize),
    /// Video `k` ended so.
    End {
        /// Index in the shard.
        k: usize,
        /// The clip id.
        id: &'a str,
        /// What happened.
        outcome: &'a VideoOutcome,
    },
}

/// The videos directly in `root`, sorted by name.
pub fn list_videos(root: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(root).map_err(|e| Error::Input {
        path: root.into(),
        reason: format!("cannot list the video folder: {e}"),
    })?;
    let mut videos: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    videos.sort();
    Ok(videos)
}

/// Writes one clip per video of `root` under `out` (`out/<stem>/frames/%06d.png` and
/// `out/<stem>/flow.npy`, `[2, H, W]`); returns each video's outcome, by id.
pub fn prepare_videos(
    root: &Path,
    out: &Path,
    raft: &Raft,
    opts: &VideoOptions,
    device: &Device,
    mut on_event: impl FnMut(VideoEvent<'_>),
) -> Result<Vec<(String, VideoOutcome)>> {
    let (i, n) = opts.shard;
    if n == 0 || i >= n {
        return Err(Error::Options(format!(
            "shard {}/{n} does not exist",
            i + 1
        )));
    }
    if opts.flow_window == 0 || opts.iters == 0 {
        return Err(Error::Options(
            "the flow window and RAFT's updates must be at least 1".into(),
        ));
    }
    if opts.size == Some(0) || opts.max_frames.is_some_and(|m| m < 2) {
        return Err(Error::Options(
            "--size must be at least 1 and --max-frames at least 2".into(),
        ));
    }
    let videos: Vec<PathBuf> = list_videos(root)?
        .into_iter()
        .enumerate()
        .filter(|(k, _)| k % n == i)
        .map(|(_, p)| p)
        .collect();
    if videos.is_empty() {
        return Err(Error::Input {
            path: root.into(),
            reason: format!(
                "no video in this folder (or shard) ({})",
                VIDEO_EXTENSIONS.map(|e| format!(".{e}")).join(", ")
            ),
        });
    }
    std::fs::create_dir_all(out).map_err(|e| Error::Output {
        path: out.into(),
        reason: e.to_string(),
    })?;
    let total = videos.len();
    let mut outcomes = Vec::with_capacity(total);
    for (k, video) in videos.iter().enumerate() {
        let id = video
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let target = out.join(&id);
        let outcome = if target.is_dir() {
            VideoOutcome::Skipped
        } else {
            match one_video(
                video,
                &target,
                &id,
                raft,
                opts,
                device,
                k,
                total,
                &mut on_event,
            ) {
                Ok((frames, pairs)) => VideoOutcome::Done { frames, pairs },
                Err(e) => VideoOutcome::Failed(e),
            }
        };
        on_event(VideoEvent::End {
            k,
            id: &id,
            outcome: &outcome,
        });
        outcomes.push((id, outcome));
    }
    // The temporary folders' parent, once empty.
    let _ = std::fs::remove_dir(out.join(".partial"));
    Ok(outcomes)
}

#[allow(clippy::too_many_arguments)]
fn one_video(
    path: &Path,
    target: &Path,
    id: &str,
    raft: &Raft,
    opts: &VideoOptions,
    device: &Device,
    k: usize,
    total: usize,
    on_event: &mut impl FnMut(VideoEvent<'_>),
) -> Result<(usize, usize)> {
    let video = data::Video::open(path)?;
    let info = video.info().clone();
    let frames = opts.max_frames.map_or(info.frames, |m| m.min(info.frames));
    if frames < 2 {
        return Err(Error::Input {
            path: path.into(),
            reason: format!("{} frame(s): a clip needs at least two", info.frames),
        });
    }
    let (w, h) = match opts.size {
        None => (info.width, info.height),
        Some(s) => {
            let short = info.width.min(info.height) as f64;
            let even =
                |v: usize| (((v as f64 * s as f64 / short) / 2.0).round() as usize * 2).max(2);
            (even(info.width), even(info.height))
        }
    };
    let min = model::flow::MIN_SIDE;
    if w.min(h) < min {
        return Err(Error::Input {
            path: path.into(),
            reason: format!("{w}x{h} frames: RAFT needs at least {min} pixels on each side"),
        });
    }
    on_event(VideoEvent::Start {
        k,
        total,
        id,
        frames,
    });
    let parent = target.parent().unwrap_or(Path::new("."));
    let tmp = formats::atomic::temp_dir(&parent.join(".partial"), id)?;
    let frames_dir = tmp.join("frames");
    std::fs::create_dir_all(&frames_dir).map_err(|e| Error::Output {
        path: frames_dir.clone(),
        reason: e.to_string(),
    })?;
    let pairs = opts.flow_window.min(frames - 1);
    let mut sum = vec![0f64; 2 * w * h];
    let mut previous: Option<image::RgbImage> = None;
    let written = (|| -> Result<()> {
        for (t, frame) in video.frames()?.take(frames).enumerate() {
            let img = frame?.into_image();
            let img = if (img.width() as usize, img.height() as usize) == (w, h) {
                img
            } else {
                image::imageops::resize(
                    &img,
                    w as u32,
                    h as u32,
                    image::imageops::FilterType::CatmullRom,
                )
            };
            formats::image_io::save_png(&frames_dir.join(format!("{t:06}.png")), &img)?;
            if t >= 1 && t <= pairs {
                let a = previous.as_ref().expect("the previous frame");
                let flow: MotionField = estimate_flow(raft, a, &img, opts.iters, device)?;
                for (s, v) in sum.iter_mut().zip(flow.as_planar()) {
                    *s += f64::from(*v);
                }
            }
            previous = (t < pairs).then_some(img);
            on_event(VideoEvent::Frame(t));
        }
        let mean: Vec<f32> = sum.iter().map(|s| (s / pairs as f64) as f32).collect();
        formats::npy::write_npy(&tmp.join("flow.npy"), &[2, h, w], &mean)?;
        Ok(())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, target).map_err(|e| Error::Output {
        path: target.into(),
        reason: format!("cannot move the finished clip into place: {e}"),
    })?;
    formats::atomic::sync_dir(parent);
    Ok((frames, pairs))
}
