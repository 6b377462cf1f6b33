//! Rendering an animation into files: every frame once, into every output and its layers.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use sim::{Mask, MotionField};

use crate::{AnimateOptions, Format, Frame, FrameWriter, Renderer, Result, Still};

/// What to animate.
pub struct AnimationJob {
    /// The photo.
    pub still: Still,
    /// Its motion (pixels per frame at its own size).
    pub motion: MotionField,
    /// The fluid (for the pixel renderer), at the photo's size.
    pub mask: Option<Mask>,
    /// The renderer.
    pub renderer: Renderer,
    /// Animation options.
    pub opts: AnimateOptions,
}

impl AnimationJob {
    /// Renders frames `ts` (each in `0..=N`) and hands each to `on_frame` as soon as it is done
    /// (see [`animate`](crate::animate)).
    pub fn render(
        &self,
        ts: impl IntoIterator<Item = usize>,
        device: &Device,
        on_frame: impl FnMut(Frame) -> Result<()>,
    ) -> Result<()> {
        crate::animate(
            &self.renderer,
            &self.still,
            &self.motion,
            self.mask.as_ref(),
            &self.opts,
            ts,
            device,
            on_frame,
        )
    }
}

/// One output of an animation: a path, its format and, for GIF, an optional width.
pub struct OutputSpec {
    /// Where.
    pub path: PathBuf,
    /// As what.
    pub format: Format,
    /// GIF frames scaled to this width.
    pub gif_width: Option<u32>,
}

/// `<stem>_<what>.<ext>` next to `out` (`<name>_<what>` for PNG folders).
fn layer_path(out: &Path, what: &str, format: Format) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match format {
        Format::Png => format!(
            "{}_{what}",
            out.file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        ),
        f => format!("{stem}_{what}.{}", f.extension()),
    };
    out.with_file_name(name)
}

/// Renders every frame of `job` once into every output (and its layers); `on_frame` is called
/// after each frame; returns the paths written. Files appear only when complete.
pub fn write_animation(
    job: &AnimationJob,
    outputs: &[OutputSpec],
    fps: f64,
    device: &Device,
    mut on_frame: impl FnMut(&Frame),
) -> Result<Vec<PathBuf>> {
    let n = job.opts.frames;
    let (w, h) = (job.still.width, job.still.height);
    let mut writers = Vec::new();
    for o in outputs {
        let mut main = FrameWriter::create(&o.path, o.format, w, h, 3, n, fps)?;
        if let Some(gw) = o.gif_width {
            main = main.gif_width(gw);
        }
        let layers = if job.opts.layers {
            Some([
                FrameWriter::create(
                    &layer_path(&o.path, "background", o.format),
                    o.format,
                    w,
                    h,
                    3,
                    n,
                    fps,
                )?,
                FrameWriter::create(
                    &layer_path(&o.path, "fluid", o.format),
                    o.format,
                    w,
                    h,
                    3,
                    n,
                    fps,
                )?,
                FrameWriter::create(
                    &layer_path(&o.path, "alpha", o.format),
                    o.format,
                    w,
                    h,
                    1,
                    n,
                    fps,
                )?,
            ])
        } else {
            None
        };
        writers.push((main, layers));
    }
    job.render(0..n, device, |frame| {
        for (main, layers) in writers.iter_mut() {
            main.write(&frame.image)?;
            if let (Some(ws), Some(l)) = (layers.as_mut(), frame.layers.as_ref()) {
                ws[0].write(&l.background)?;
                ws[1].write(&l.fluid)?;
                ws[2].write(&l.alpha)?;
            }
        }
        on_frame(&frame);
        Ok(())
    })?;
    let mut written = Vec::new();
    for (main, layers) in writers {
        written.push(main.finish()?);
        for w in layers.into_iter().flatten() {
            written.push(w.finish()?);
        }
    }
    Ok(written)
}
