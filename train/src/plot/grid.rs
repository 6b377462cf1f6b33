//! Sample pictures of a run: a grid of named image columns, one row per item, and the same for
//! flows as colours.

use std::path::Path;

use burn::prelude::*;
use image::{Rgb, RgbImage};
use plotters::prelude::*;

use super::{plot_error, save, text_available};
use crate::Result;

/// The smallest side of a tile in a sample picture: smaller images are enlarged (nearest
/// neighbour, by a whole factor) so that a 64 px run is still readable.
pub const MIN_TILE: usize = 256;

/// Height of the header row that names the columns.
const HEADER: u32 = 28;

/// One row per item and one named column per image (`input | prediction | target`, and for the
/// joint stage `background | fluid | alpha`): images in [-1, 1] `[B, C, H, W]` (C = 1 or 3),
/// each tile enlarged to at least [`MIN_TILE`] pixels, the names in a header row (when a font
/// is available), a white gap between tiles.
pub fn sample_grid(path: &Path, columns: &[(&str, Tensor<4>)]) -> Result<()> {
    let Some((_, first)) = columns.first() else {
        return Ok(());
    };
    let [b, _, h, w] = first.dims();
    let k = MIN_TILE.div_ceil(w.min(h).max(1)).max(1);
    let (tw, th) = (w * k, h * k);
    let gap = 4usize;
    let text = text_available();
    let header = if text { HEADER as usize } else { 0 };
    let n = columns.len();
    let (iw, ih) = (n * tw + (n - 1) * gap, header + b * th + (b - 1) * gap);
    let mut img = RgbImage::from_pixel(iw as u32, ih as u32, Rgb([255, 255, 255]));
    for (col, (_, t)) in columns.iter().enumerate() {
        let [_, c, _, _] = t.dims();
        let v = model::tensor_to_vec(t.clone());
        for i in 0..b {
            for y in 0..th {
                for x in 0..tw {
                    let (sy, sx) = (y / k, x / k);
                    let px: [u8; 3] = std::array::from_fn(|ch| {
                        let ch = ch.min(c - 1);
                        ((v[((i * c + ch) * h + sy) * w + sx] * 0.5 + 0.5).clamp(0.0, 1.0) * 255.0)
                            .round() as u8
                    });
                    img.put_pixel(
                        (col * (tw + gap) + x) as u32,
                        (header + i * (th + gap) + y) as u32,
                        Rgb(px),
                    );
                }
            }
        }
    }
    if text {
        let (w32, h32) = img.dimensions();
        let mut buffer = img.into_raw();
        {
            let root = BitMapBackend::with_buffer(&mut buffer, (w32, h32)).into_drawing_area();
            for (col, (name, _)) in columns.iter().enumerate() {
                let x = (col * (tw + gap) + tw / 2) as i32;
                let style = ("sans-serif", 20).into_font().color(&BLACK).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                );
                root.draw_text(name, &style, (x, HEADER as i32 / 2))
                    .map_err(|e| plot_error(path, e))?;
            }
            root.present().map_err(|e| plot_error(path, e))?;
        }
        img = RgbImage::from_raw(w32, h32, buffer).expect("buffer of w * h RGB pixels");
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
    sample_grid(
        path,
        &[
            ("predicted motion", images(&p)),
            ("target motion", images(&t)),
        ],
    )
}
