//! Flow visualisation: the Middlebury colour wheel (Baker et al., "A Database and Evaluation
//! Methodology for Optical Flow", IJCV 2011), optionally with arrows over the photo.

use std::path::Path;

use image::{Rgb, RgbImage};

use crate::{Error, Mask, MotionField, Result};

/// How to draw a flow picture.
#[derive(Clone, Debug)]
pub struct VizOptions {
    /// Speed (pixels per frame) that maps to full saturation; `None` = the field's maximum.
    pub max_speed: Option<f32>,
    /// Draw arrows every this many pixels; `None` = colour only.
    pub arrow_spacing: Option<usize>,
    /// Arrow length per pixel-per-frame of speed, in pixels; `None` = fit the spacing.
    pub arrow_scale: Option<f32>,
}

impl VizOptions {
    /// The default colours with arrows about every 1/24 of a `width x height` field's larger
    /// side (at least 12 pixels apart): the pictures of `slr motion`, `slr flow` and the editor.
    pub fn arrows_for(width: usize, height: usize) -> Self {
        Self {
            arrow_spacing: Some((width.max(height) / 24).max(12)),
            ..Self::default()
        }
    }
}

impl Default for VizOptions {
    fn default() -> Self {
        Self {
            max_speed: None,
            arrow_spacing: Some(32),
            arrow_scale: None,
        }
    }
}

/// The 55 colours of the Middlebury wheel: red-yellow 15, yellow-green 6, green-cyan 4,
/// cyan-blue 11, blue-magenta 13, magenta-red 6.
fn colour_wheel() -> Vec<[f32; 3]> {
    let segments: [(usize, [f32; 3], [f32; 3]); 6] = [
        (15, [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]),
        (6, [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]),
        (4, [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]),
        (11, [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]),
        (13, [0.0, 0.0, 1.0], [1.0, 0.0, 1.0]),
        (6, [1.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
    ];
    let mut wheel = Vec::with_capacity(55);
    for (n, from, to) in segments {
        for i in 0..n {
            let t = i as f32 / n as f32;
            wheel.push([0, 1, 2].map(|c| from[c] + (to[c] - from[c]) * t));
        }
    }
    wheel
}

/// The colour of one flow vector, already divided by the saturation speed.
fn flow_colour(wheel: &[[f32; 3]], u: f32, v: f32) -> [u8; 3] {
    let rad = (u * u + v * v).sqrt();
    let a = (-v).atan2(-u) / std::f32::consts::PI;
    let fk = (a + 1.0) / 2.0 * (wheel.len() - 1) as f32;
    let k0 = fk.floor() as usize % wheel.len();
    let k1 = (k0 + 1) % wheel.len();
    let f = fk - fk.floor();
    [0, 1, 2].map(|c| {
        let col = (1.0 - f) * wheel[k0][c] + f * wheel[k1][c];
        let col = if rad <= 1.0 {
            1.0 - rad * (1.0 - col)
        } else {
            col * 0.75
        };
        (255.0 * col).round().clamp(0.0, 255.0) as u8
    })
}

/// Renders the flow as colours; pixels outside `mask` show the photo dimmed (or white without
/// a photo). With `arrow_spacing`, arrows are drawn over the result.
pub fn render_flow(
    flow: &MotionField,
    photo: Option<&RgbImage>,
    mask: Option<&Mask>,
    opts: &VizOptions,
) -> RgbImage {
    let (w, h) = (flow.width(), flow.height());
    let max = opts.max_speed.unwrap_or_else(|| flow.max_speed()).max(1e-6);
    let wheel = colour_wheel();
    let mut img = RgbImage::new(w as u32, h as u32);
    for y in 0..h {
        for x in 0..w {
            let inside = mask.is_none_or(|m| m.get(x, y));
            let px = if inside {
                let [u, v] = flow.get(x, y);
                let c = flow_colour(&wheel, u / max, v / max);
                match photo {
                    // Over a photo, mix the colour with the photo's luminance so texture shows.
                    Some(p) => {
                        let q = p.get_pixel(x as u32, y as u32).0;
                        let l = (0.299 * q[0] as f32 + 0.587 * q[1] as f32 + 0.114 * q[2] as f32)
                            / 255.0;
                        c.map(|ch| (ch as f32 * (0.55 + 0.45 * l)).round() as u8)
                    }
                    None => c,
                }
            } else {
                match photo {
                    Some(p) => p
                        .get_pixel(x as u32, y as u32)
                        .0
                        .map(|ch| (ch as f32 * 0.45) as u8),
                    None => [255, 255, 255],
                }
            };
            img.put_pixel(x as u32, y as u32, Rgb(px));
        }
    }
    if let Some(spacing) = opts.arrow_spacing.filter(|&s| s > 0) {
        let scale = opts.arrow_scale.unwrap_or(0.9 * spacing as f32 / max);
        draw_arrows(&mut img, flow, mask, spacing, scale);
    }
    img
}

/// Writes [`render_flow`] as a PNG.
pub fn save_flow_png(
    path: &Path,
    flow: &MotionField,
    photo: Option<&RgbImage>,
    mask: Option<&Mask>,
    opts: &VizOptions,
) -> Result<()> {
    if let Some(p) = photo
        && (p.width() as usize != flow.width() || p.height() as usize != flow.height())
    {
        return Err(Error::SizeMismatch {
            what: "photo for the flow picture".into(),
            got_w: p.width() as usize,
            got_h: p.height() as usize,
            want_w: flow.width(),
            want_h: flow.height(),
        });
    }
    Ok(formats::image_io::save_png(
        path,
        &render_flow(flow, photo, mask, opts),
    )?)
}

fn draw_arrows(
    img: &mut RgbImage,
    flow: &MotionField,
    mask: Option<&Mask>,
    spacing: usize,
    scale: f32,
) {
    let (w, h) = (flow.width(), flow.height());
    let half = spacing / 2;
    for y in (half..h).step_by(spacing) {
        for x in (half..w).step_by(spacing) {
            if mask.is_some_and(|m| !m.get(x, y)) {
                continue;
            }
            let [u, v] = flow.get(x, y);
            let (dx, dy) = (u * scale, v * scale);
            let len = (dx * dx + dy * dy).sqrt();
            if len < 1.0 {
                continue;
            }
            let (x0, y0) = (x as f32, y as f32);
            let (x1, y1) = (x0 + dx, y0 + dy);
            for (ox, oy, col) in [(1.0, 1.0, [0u8, 0, 0]), (0.0, 0.0, [255u8, 255, 255])] {
                line(img, x0 + ox, y0 + oy, x1 + ox, y1 + oy, col);
                // Arrow head: two strokes at +-150 degrees from the direction.
                let head = (len * 0.35).clamp(2.0, 8.0);
                let (cx, cy) = (dx / len, dy / len);
                for s in [-1.0f32, 1.0] {
                    let (c, sn) = (150f32.to_radians().cos(), s * 150f32.to_radians().sin());
                    let (hx, hy) = (cx * c - cy * sn, cx * sn + cy * c);
                    line(
                        img,
                        x1 + ox,
                        y1 + oy,
                        x1 + ox + hx * head,
                        y1 + oy + hy * head,
                        col,
                    );
                }
            }
        }
    }
}

fn line(img: &mut RgbImage, x0: f32, y0: f32, x1: f32, y1: f32, col: [u8; 3]) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f32 / n as f32;
        let (x, y) = ((x0 + (x1 - x0) * t).round(), (y0 + (y1 - y0) * t).round());
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, Rgb(col));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wheel_has_55_colours_and_right_is_red() {
        let wheel = colour_wheel();
        assert_eq!(wheel.len(), 55);
        // Flow to the right (+u) at full speed is red in the Middlebury convention.
        let c = flow_colour(&wheel, 1.0, 0.0);
        assert!(c[0] > 200 && c[1] < 60 && c[2] < 60, "{c:?}");
        // Zero flow is white.
        assert_eq!(flow_colour(&wheel, 0.0, 0.0), [255, 255, 255]);
    }
}
