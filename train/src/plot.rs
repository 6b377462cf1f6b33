//! PNG figures of a run: loss curves, validation curve, sample grids (drawn with `image`; no
//! plotting dependency).

use std::path::Path;

use burn::prelude::*;
use image::{Rgb, RgbImage};

use crate::{Error, Result};

const W: u32 = 640;
const H: u32 = 360;
const MARGIN: u32 = 30;
const COLOURS: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// A line chart of `series` (x, y) on a shared log-y axis; each series gets a colour.
pub fn line_chart(path: &Path, series: &[Vec<(f64, f64)>]) -> Result<()> {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flatten()
        .copied()
        .filter(|p| p.1 > 0.0 && p.1.is_finite())
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    let (x0, x1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
        (a.min(p.1.ln()), b.max(p.1.ln()))
    });
    let sx = |x: f64| MARGIN as f64 + (x - x0) / (x1 - x0).max(1e-12) * (W - 2 * MARGIN) as f64;
    let sy = |y: f64| {
        (H - MARGIN) as f64 - (y.ln() - y0) / (y1 - y0).max(1e-12) * (H - 2 * MARGIN) as f64
    };
    for x in MARGIN..W - MARGIN {
        img.put_pixel(x, H - MARGIN, Rgb([0, 0, 0]));
    }
    for y in MARGIN..H - MARGIN {
        img.put_pixel(MARGIN, y, Rgb([0, 0, 0]));
    }
    for (i, s) in series.iter().enumerate() {
        let c = Rgb(COLOURS[i % COLOURS.len()]);
        let s: Vec<(f64, f64)> = s
            .iter()
            .copied()
            .filter(|p| p.1 > 0.0 && p.1.is_finite())
            .map(|(x, y)| (sx(x), sy(y)))
            .collect();
        for w in s.windows(2) {
            let n = ((w[1].0 - w[0].0).abs().max((w[1].1 - w[0].1).abs()).ceil() as usize).max(1);
            for k in 0..=n {
                let t = k as f64 / n as f64;
                let (x, y) = (
                    w[0].0 + t * (w[1].0 - w[0].0),
                    w[0].1 + t * (w[1].1 - w[0].1),
                );
                if x >= 0.0 && y >= 0.0 && (x as u32) < W && (y as u32) < H {
                    img.put_pixel(x as u32, y as u32, c);
                }
            }
        }
        if s.len() == 1 {
            let (x, y) = s[0];
            img.put_pixel(x as u32, y as u32, c);
        }
    }
    save(&img, path)
}

fn save(img: &RgbImage, path: &Path) -> Result<()> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| Error::file(d, e))?;
    }
    img.save(path).map_err(|e| Error::file(path, e))
}

fn read_jsonl(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// `RUN/loss.png` (every loss term of `log.jsonl` over iterations, log scale) and
/// `RUN/validation.png` (validation L1). Best effort: a figure that cannot be drawn is skipped.
pub fn plot_run(run: &Path) {
    let log = read_jsonl(&run.join("log.jsonl"));
    let mut names: Vec<String> = log
        .first()
        .and_then(|l| l.as_object())
        .map(|o| {
            o.keys()
                .filter(|k| !matches!(k.as_str(), "iteration" | "seconds" | "lr_g" | "lr_d"))
                .cloned()
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    let series: Vec<Vec<(f64, f64)>> = names
        .iter()
        .map(|n| {
            log.iter()
                .filter_map(|l| Some((l.get("iteration")?.as_f64()?, l.get(n)?.as_f64()?)))
                .collect()
        })
        .collect();
    if let Err(e) = line_chart(&run.join("loss.png"), &series) {
        tracing::warn!("loss plot: {e}");
    }
    let val = read_jsonl(&run.join("validation.jsonl"));
    let series = vec![
        val.iter()
            .filter_map(|l| Some((l.get("iteration")?.as_f64()?, l.get("l1")?.as_f64()?)))
            .collect(),
    ];
    if let Err(e) = line_chart(&run.join("validation.png"), &series) {
        tracing::warn!("validation plot: {e}");
    }
}

/// Rows of `prediction | target` for every item, images in [-1, 1] `[B, 3, H, W]`.
pub fn sample_grid(path: &Path, pred: Tensor<4>, target: Tensor<4>) -> Result<()> {
    let [b, c, h, w] = pred.dims();
    let p = model::tensor_to_vec(pred);
    let t = model::tensor_to_vec(target);
    let mut img = RgbImage::new(2 * w as u32, (b * h) as u32);
    for i in 0..b {
        for (col, src) in [&p, &t].into_iter().enumerate() {
            for y in 0..h {
                for x in 0..w {
                    let px: [u8; 3] = std::array::from_fn(|k| {
                        let ch = k.min(c - 1);
                        ((src[((i * c + ch) * h + y) * w + x] * 0.5 + 0.5).clamp(0.0, 1.0) * 255.0)
                            .round() as u8
                    });
                    img.put_pixel((col * w + x) as u32, (i * h + y) as u32, Rgb(px));
                }
            }
        }
    }
    save(&img, path)
}

/// Rows of `prediction | target` flows `[B, 2, H, W]` as colours (one scale: the largest speed
/// of the targets).
pub fn flow_grid(path: &Path, pred: Tensor<4>, target: Tensor<4>) -> Result<()> {
    let [b, _, h, w] = pred.dims();
    let device = pred.device();
    let (p, t) = (model::tensor_to_vec(pred), model::tensor_to_vec(target));
    let field = |v: &[f32], i: usize| {
        sim::MotionField::from_planar(w, h, v[i * 2 * h * w..(i + 1) * 2 * h * w].to_vec())
            .expect("planar [2, H, W]")
    };
    let max = (0..b)
        .map(|i| field(&t, i).max_speed())
        .fold(1e-6f32, f32::max);
    let opts = sim::VizOptions {
        max_speed: Some(max),
        ..Default::default()
    };
    let images = |v: &[f32]| {
        let mut out = Vec::with_capacity(b * 3 * h * w);
        for i in 0..b {
            let img = sim::render_flow(&field(v, i), None, None, &opts);
            for c in 0..3 {
                out.extend(img.pixels().map(|px| px.0[c] as f32 / 127.5 - 1.0));
            }
        }
        model::tensor_from_vec(out, [b, 3, h, w], &device)
    };
    sample_grid(path, images(&p), images(&t))
}
