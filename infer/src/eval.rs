//! Evaluation as the official scripts do it (`evaluation/animation/eval_*.py`): every frame of
//! a predicted sequence against the ground-truth video resized to the prediction's size, in the
//! whole image ("all") and in the fluid region ("fluid": the prediction outside the region
//! replaced by the input still, region = `|flow_gt| > 0.1 x mean`, the flow resized
//! bilinearly). Overall values are means over all frames of all videos.

use std::collections::BTreeMap;

use burn::prelude::*;
use model::tensor_from_vec;
use serde::{Deserialize, Serialize};
use sim::MotionField;

use crate::{MetricNet, Metrics, Result, Still};

/// Metrics of the whole image and of the fluid region.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionMetrics {
    /// Whole image.
    pub all: Metrics,
    /// Fluid region (prediction outside it replaced by the input).
    pub fluid: Metrics,
}

/// One video's result.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VideoReport {
    /// Mean over its frames, whole image.
    pub all: Metrics,
    /// Mean over its frames, fluid region.
    pub fluid: Metrics,
    /// Number of frames evaluated.
    pub frames: usize,
    /// Every frame.
    pub per_frame: Vec<RegionMetrics>,
}

/// A whole evaluation: overall means and every video.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Means over all frames of all videos.
    pub overall: RegionMetrics,
    /// By video (scene) name.
    pub videos: BTreeMap<String, VideoReport>,
    /// Videos that could not be evaluated, with the reason.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub failed: BTreeMap<String, String>,
    /// How the numbers were made (absent in reports of older versions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setup: Option<EvalSetup>,
}

/// What an evaluation ran: enough to tell two reports apart and to repeat one.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalSetup {
    /// The slr version that wrote the report.
    pub slr_version: String,
    /// The checkpoint (as given) and the generator file read, when a network was evaluated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<String>,
    /// The working size W of the network (pixels; square).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<usize>,
    /// Frames per video.
    pub frames: usize,
    /// The dataset and its root, for a dataset evaluation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
    /// The align file, when the flows were scaled by one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub align: Option<String>,
    /// The shard `i/n` evaluated (1-based), when not all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
}

fn mean(items: impl Iterator<Item = Metrics>) -> Metrics {
    let (mut m, mut n) = (Metrics::default(), 0usize);
    for x in items {
        m.lpips += x.lpips;
        m.lpips_slr += x.lpips_slr;
        m.psnr += x.psnr;
        m.ssim += x.ssim;
        n += 1;
    }
    if n > 0 {
        let k = n as f64;
        m = Metrics {
            lpips: m.lpips / k,
            lpips_slr: m.lpips_slr / k,
            psnr: m.psnr / k,
            ssim: m.ssim / k,
        };
    }
    m
}

impl VideoReport {
    /// From per-frame values.
    pub fn from_frames(per_frame: Vec<RegionMetrics>) -> Self {
        Self {
            all: mean(per_frame.iter().map(|f| f.all)),
            fluid: mean(per_frame.iter().map(|f| f.fluid)),
            frames: per_frame.len(),
            per_frame,
        }
    }
}

impl EvalReport {
    /// Recomputes the overall means from every frame of every video.
    pub fn finish(&mut self) {
        let frames = || self.videos.values().flat_map(|v| v.per_frame.iter());
        self.overall = RegionMetrics {
            all: mean(frames().map(|f| f.all)),
            fluid: mean(frames().map(|f| f.fluid)),
        };
    }

    /// Merges shards: the union of their videos (and failures), overall recomputed.
    pub fn merge(parts: impl IntoIterator<Item = EvalReport>) -> Self {
        let mut out = EvalReport::default();
        for p in parts {
            out.videos.extend(p.videos);
            out.failed.extend(p.failed);
            // The shards of one evaluation share their setup, but for the shard itself.
            if out.setup.is_none() {
                out.setup = p.setup.map(|s| EvalSetup { shard: None, ..s });
            }
        }
        out.failed.retain(|k, _| !out.videos.contains_key(k));
        out.finish();
        out
    }

    /// A Markdown table like the paper's Table 1 (overall, then every video).
    pub fn table(&self) -> String {
        let mut s = String::from(
            "| video | region | LPIPS | LPIPS (SLR-SFS) | PSNR (dB) | SSIM | frames |\n|---|---|---|---|---|---|---|\n",
        );
        let frames: usize = self.videos.values().map(|v| v.frames).sum();
        let row = |s: &mut String, name: &str, region: &str, m: &Metrics, n: usize| {
            s.push_str(&format!(
                "| {name} | {region} | {:.4} | {:.4} | {:.3} | {:.4} | {n} |\n",
                m.lpips, m.lpips_slr, m.psnr, m.ssim
            ));
        };
        row(&mut s, "**overall**", "all", &self.overall.all, frames);
        row(&mut s, "**overall**", "fluid", &self.overall.fluid, frames);
        for (name, v) in &self.videos {
            row(&mut s, name, "all", &v.all, v.frames);
            row(&mut s, name, "fluid", &v.fluid, v.frames);
        }
        s
    }
}

/// Compares predicted frames with ground-truth frames of one video.
pub struct SequenceEvaluator<'a> {
    net: &'a MetricNet,
    device: Device,
    width: usize,
    height: usize,
    mask: Vec<f32>,
    input: Vec<f32>,
    per_frame: Vec<RegionMetrics>,
}

fn planar(img: &image::RgbImage) -> Vec<f32> {
    Still::from_image(img).rgb
}

impl<'a> SequenceEvaluator<'a> {
    /// Prepares the fluid region and the input at the prediction size `width x height`:
    /// `flow` (ground truth, any size) resized bilinearly, `input` resized as PIL does.
    pub fn new(
        net: &'a MetricNet,
        flow: &MotionField,
        input: &Still,
        width: usize,
        height: usize,
        device: &Device,
    ) -> Result<Self> {
        crate::check_metric_size(width, height, "the evaluated frames")?;
        let u = sim::resample::bilinear_plane(flow.u(), flow.width(), flow.height(), width, height);
        let v = sim::resample::bilinear_plane(flow.v(), flow.width(), flow.height(), width, height);
        let speed: Vec<f32> = u
            .iter()
            .zip(&v)
            .map(|(a, b)| (a * a + b * b).sqrt())
            .collect();
        let threshold =
            0.1 * speed.iter().map(|&s| s as f64).sum::<f64>() / speed.len().max(1) as f64;
        let mask = speed
            .iter()
            .map(|&s| if s as f64 > threshold { 1.0 } else { 0.0 })
            .collect();
        Ok(Self {
            net,
            device: device.clone(),
            width,
            height,
            mask,
            input: input.resized(width, height).rgb,
            per_frame: Vec::new(),
        })
    }

    /// The fluid region at the prediction size, row-major `[H, W]` of 0/1.
    pub fn fluid_mask(&self) -> &[f32] {
        &self.mask
    }

    /// Adds one frame: `pred` at the prediction size (8-bit, as written to PNG), `gt` at its own
    /// size (resized to the prediction's, PIL bilinear).
    pub fn add(&mut self, pred: &image::RgbImage, gt: &image::RgbImage) -> Result<RegionMetrics> {
        let (w, h) = (self.width, self.height);
        if (pred.width() as usize, pred.height() as usize) != (w, h) {
            return Err(crate::Error::Options(format!(
                "a predicted frame is {}x{}, the evaluation runs at {w}x{h}",
                pred.width(),
                pred.height()
            )));
        }
        let p = planar(pred);
        let g = Still::from_image(gt).resized(w, h).rgb;
        let plane = w * h;
        let fluid: Vec<f32> = p
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let m = self.mask[i % plane];
                x * m + self.input[i] * (1.0 - m)
            })
            .collect();
        let preds = tensor_from_vec([p, fluid].concat(), [2, 3, h, w], &self.device);
        let gts = tensor_from_vec([g.clone(), g].concat(), [2, 3, h, w], &self.device);
        let m = self.net.evaluate(preds, gts)?;
        let r = RegionMetrics {
            all: m[0],
            fluid: m[1],
        };
        self.per_frame.push(r);
        Ok(r)
    }

    /// The video's report.
    pub fn finish(self) -> VideoReport {
        VideoReport::from_frames(self.per_frame)
    }
}

/// Evaluates `preds` (8-bit frames) against `gts` frame by frame.
pub fn evaluate_sequence(
    net: &MetricNet,
    preds: &[image::RgbImage],
    gts: &[image::RgbImage],
    flow: &MotionField,
    input: &Still,
    device: &Device,
) -> Result<VideoReport> {
    let Some(first) = preds.first() else {
        return Err(crate::Error::Options("no predicted frame".into()));
    };
    let mut ev = SequenceEvaluator::new(
        net,
        flow,
        input,
        first.width() as usize,
        first.height() as usize,
        device,
    )?;
    for (p, g) in preds.iter().zip(gts) {
        if p.dimensions() != first.dimensions() {
            return Err(crate::Error::Options(
                "predicted frames differ in size".into(),
            ));
        }
        ev.add(p, g)?;
    }
    Ok(ev.finish())
}

/// How a dataset scene is animated for evaluation.
#[derive(Clone, Debug)]
pub struct SceneOptions {
    /// Animation options (size W, frames N, speed).
    pub animate: crate::AnimateOptions,
    /// Multiply the flow by `align[scene] / N` (the official `_align` evaluations), when given.
    pub align: Option<BTreeMap<String, u32>>,
}

/// Animates one scene with its ground-truth motion (the official test script: `_input.jpg`
/// and the clip's motion at raw size) and evaluates every frame against its video; frames are
/// quantised to 8 bits as the official PNGs are.
pub fn evaluate_scene(
    renderer: &crate::Renderer,
    net: &MetricNet,
    clip: &data::Clip,
    opts: &SceneOptions,
    device: &Device,
    mut on_frame: impl FnMut(usize),
) -> Result<VideoReport> {
    let source = data::FrameSource::open(clip)?;
    let n = opts.animate.frames;
    if source.len() < n {
        return Err(crate::Error::Options(format!(
            "{}: the video has {} frames, {n} are evaluated",
            clip.id,
            source.len()
        )));
    }
    let gts = source.read(&(0..n).collect::<Vec<_>>())?;
    let still = match &clip.input {
        Some(p) => Still::load(p)?,
        None => Still::from_image(&gts[0]),
    };
    let mut flow = data::read_motion(&clip.motion)?;
    if let Some(align) = &opts.align {
        let a = align
            .get(&clip.id)
            .ok_or_else(|| crate::Error::Options(format!("{}: not in the align file", clip.id)))?;
        let k = *a as f32 / n as f32;
        flow.scale(k, k);
    }
    let mut ev = SequenceEvaluator::new(net, &flow, &still, still.width, still.height, device)?;
    crate::animate(
        renderer,
        &still,
        &flow,
        None,
        &opts.animate,
        0..n,
        device,
        |frame| {
            let img = crate::planar_to_image(&frame.image, still.width, still.height);
            ev.add(&img, &gts[frame.index])?;
            on_frame(frame.index);
            Ok(())
        },
    )?;
    Ok(ev.finish())
}
