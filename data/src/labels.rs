//! Labels of the SLR training: rock polygons (LabelBee `polygonTool` JSON, as
//! `fluid_region_rock_labels/all/<id>.png.json`) rasterised to a mask, and the alpha labels the
//! official training derives from the motion and the rocks.

use std::path::Path;

use sim::{Mask, MotionField};

use crate::{Error, Result};

/// Rock polygons of one clip, in pixels of the labelled frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RockLabels {
    /// Width of the labelled frame.
    pub width: usize,
    /// Height of the labelled frame.
    pub height: usize,
    /// Polygons, each a list of `(x, y)` vertices.
    pub polygons: Vec<Vec<(f64, f64)>>,
}

/// The largest labelled frame, pixels (a 256 Mpx photo); the mask is allocated at that size.
pub const MAX_LABEL_PIXELS: usize = 1 << 28;

impl RockLabels {
    /// Reads the LabelBee JSON: `width`, `height` and `step_1.result[].pointList[].{x, y}`.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e.to_string()))?;
        Self::parse(&text).map_err(|reason| Error::file(path, reason))
    }

    /// [`load`](Self::load) on the text; the error is the reason only.
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| format!("not valid JSON: {e}"))?;
        let dim = |k: &str| -> std::result::Result<usize, String> {
            v.get(k)
                .and_then(|x| x.as_u64())
                .filter(|&x| x > 0)
                .map(|x| x as usize)
                .ok_or(format!("'{k}' is missing or not a positive integer"))
        };
        let (width, height) = (dim("width")?, dim("height")?);
        if width
            .checked_mul(height)
            .is_none_or(|n| n > MAX_LABEL_PIXELS)
        {
            return Err(format!(
                "{width}x{height} is larger than any photo a label is for ({} Mpx at most)",
                MAX_LABEL_PIXELS >> 20
            ));
        }
        let results = v
            .get("step_1")
            .ok_or("no 'step_1' (not a LabelBee polygon export)")?
            .get("result")
            .and_then(|r| r.as_array())
            .ok_or("'step_1.result' is missing or not a list")?;
        let mut polygons = Vec::with_capacity(results.len());
        for (i, r) in results.iter().enumerate() {
            let points = r
                .get("pointList")
                .and_then(|p| p.as_array())
                .ok_or(format!("polygon {i} has no 'pointList'"))?;
            let mut poly = Vec::with_capacity(points.len());
            for (j, p) in points.iter().enumerate() {
                let coord = |k: &str| p.get(k).and_then(|c| c.as_f64()).filter(|c| c.is_finite());
                match (coord("x"), coord("y")) {
                    (Some(x), Some(y)) => poly.push((x, y)),
                    _ => {
                        return Err(format!(
                            "polygon {i}, point {j}: 'x' and 'y' must be numbers"
                        ));
                    }
                }
            }
            if poly.len() >= 2 {
                polygons.push(poly);
            }
        }
        Ok(Self {
            width,
            height,
            polygons,
        })
    }

    /// The rock mask, as the official loader draws it (`ImageDraw.polygon(outline=1, fill=1)`):
    /// Pillow's scanline fill of each polygon (with `outline == fill` Pillow draws no separate
    /// outline).
    pub fn rasterise(&self) -> Mask {
        let (w, h) = (self.width, self.height);
        let mut m = Mask::filled(w, h, false);
        for poly in &self.polygons {
            fill_polygon(&mut m, poly);
        }
        m
    }

    /// The mask at the motion's size; the labelled frame must have that size (as the official
    /// loader requires).
    pub fn mask_for(&self, path: &Path, width: usize, height: usize) -> Result<Mask> {
        if (self.width, self.height) != (width, height) {
            return Err(Error::file(
                path,
                format!(
                    "labels are for {}x{} but the clip is {width}x{height}",
                    self.width, self.height
                ),
            ));
        }
        Ok(self.rasterise())
    }
}

fn set(m: &mut Mask, x: i64, y: i64) {
    if x >= 0 && y >= 0 && (x as usize) < m.width() && (y as usize) < m.height() {
        m.set(x as usize, y as usize, true);
    }
}

fn round_up(v: f32) -> i64 {
    if v >= 0.0 {
        (v + 0.5).floor() as i64
    } else {
        -((v.abs() + 0.5).floor() as i64)
    }
}

fn round_down(v: f32) -> i64 {
    if v >= 0.0 {
        (v - 0.5).ceil() as i64
    } else {
        -((v.abs() - 0.5).ceil() as i64)
    }
}

struct Edge {
    x0: i64,
    y0: i64,
    ymin: i64,
    ymax: i64,
    dx: f32,
}

impl Edge {
    fn x_at(&self, y: i64) -> f32 {
        (y - self.y0) as f32 * self.dx + self.x0 as f32
    }
}

/// Pillow's `ImagingDrawPolygon` fill (`polygon_generic`, 8-bit image): vertices truncated to
/// integers, horizontal edges drawn as lines,
/// the other edges intersected with every integer row in f32 (an edge's last row counts twice
/// unless it is the polygon's last row; corners that would leave a gap are connected), spans
/// from `ROUND_UP(x_a)` to `ROUND_DOWN(x_b)`.
fn fill_polygon(m: &mut Mask, poly: &[(f64, f64)]) {
    let pts: Vec<(i64, i64)> = poly.iter().map(|&(x, y)| (x as i64, y as i64)).collect();
    let count = pts.len();
    // (x0, y0, x1, y1) per edge, closed. (Pillow merges runs of horizontal edges going the same
    // way; their union is the same span, so that changes nothing here.)
    let mut raw: Vec<(i64, i64, i64, i64)> = pts
        .windows(2)
        .map(|p| (p[0].0, p[0].1, p[1].0, p[1].1))
        .collect();
    if pts[count - 1] != pts[0] {
        raw.push((pts[count - 1].0, pts[count - 1].1, pts[0].0, pts[0].1));
    }
    let mut edges = Vec::new();
    let (mut ymin, mut ymax) = (m.height() as i64 - 1, 0i64);
    for &(x0, y0, x1, y1) in &raw {
        ymin = ymin.min(y0.min(y1));
        ymax = ymax.max(y0.max(y1));
        if y0 == y1 {
            // Only the part inside the mask is visited (a vertex at x = 1e18 must not mean
            // 1e18 iterations).
            for x in x0.min(x1).max(0)..=x0.max(x1).min(m.width() as i64 - 1) {
                set(m, x, y0);
            }
            continue;
        }
        edges.push(Edge {
            x0,
            y0,
            ymin: y0.min(y1),
            ymax: y0.max(y1),
            dx: (x1 - x0) as f32 / (y1 - y0) as f32,
        });
    }
    let ymin = ymin.max(0);
    let ymax = ymax.min(m.height() as i64);
    let mut xs: Vec<f32> = Vec::new();
    for y in ymin..=ymax {
        xs.clear();
        for (i, e) in edges.iter().enumerate() {
            if y < e.ymin || y > e.ymax {
                continue;
            }
            xs.push(e.x_at(y));
            if y == e.ymax && y < ymax {
                xs.push(*xs.last().expect("pushed"));
            } else if (y == e.ymin || y == e.ymax) && e.dx != 0.0 {
                // Connect discontiguous corners.
                for other in &edges[..i] {
                    if (y != other.ymin && y != other.ymax) || other.dx == 0.0 {
                        continue;
                    }
                    let last = *xs.last().expect("pushed");
                    if last.round() != other.x_at(y).round() {
                        continue;
                    }
                    let offset = if y == e.ymax { -1 } else { 1 };
                    let adjacent = e.x_at(y + offset);
                    if y + offset >= other.ymin && y + offset <= other.ymax {
                        let adjacent_other = other.x_at(y + offset);
                        let slot = xs.last_mut().expect("pushed");
                        if last > adjacent + 1.0 && last > adjacent_other + 1.0 {
                            *slot = adjacent.max(adjacent_other).round() + 1.0;
                        } else if last < adjacent - 1.0 && last < adjacent_other - 1.0 {
                            *slot = adjacent.min(adjacent_other).round() - 1.0;
                        }
                        break;
                    }
                }
            }
        }
        xs.sort_by(f32::total_cmp);
        for pair in xs.chunks_exact(2) {
            let (first, last) = (round_up(pair[0]).max(0), round_down(pair[1]));
            for x in first..=last.min(m.width() as i64 - 1) {
                set(m, x, y);
            }
        }
    }
}

/// Where a clip moves, as the official training defines it: speed >= 0.1 x the clip's mean
/// speed.
pub fn moving_mask(motion: &MotionField) -> Mask {
    let speed = motion.speed();
    let mean = speed.iter().map(|&s| s as f64).sum::<f64>() / speed.len().max(1) as f64;
    let w = motion.width();
    Mask::from_fn(w, motion.height(), |x, y| {
        speed[y * w + x] as f64 >= 0.1 * mean && mean > 0.0
    })
}

/// Label of the ignored (static) pixels.
pub const ALPHA_IGNORED: f32 = 0.5;

/// The official alpha labels, row-major `[H, W]`: 0.25 on rock and moving, 1 on moving and not
/// rock, [`ALPHA_IGNORED`] (0.5) where static.
pub fn alpha_labels(motion: &MotionField, rocks: Option<&Mask>) -> Vec<f32> {
    let moving = moving_mask(motion);
    let w = motion.width();
    (0..motion.height())
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(
            |(x, y)| match (moving.get(x, y), rocks.is_some_and(|r| r.get(x, y))) {
                (true, true) => 0.25,
                (true, false) => 1.0,
                (false, _) => ALPHA_IGNORED,
            },
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_away_vertices_cost_no_more_than_the_mask() {
        // Found by the fuzzer (fuzz/): a vertex at x = 1e18 made a horizontal edge (and a span)
        // of 1e18 pixels to visit.
        let text = r#"{"width": 40, "height": 30, "step_1": {"result": [
            {"pointList": [{"x": -1e18, "y": 5}, {"x": 1e18, "y": 5}, {"x": 20, "y": 25}]}]}}"#;
        let t = std::time::Instant::now();
        let m = RockLabels::parse(text).unwrap().rasterise();
        assert!(t.elapsed().as_secs_f64() < 1.0);
        assert!(m.get(20, 5) && m.get(0, 5) && m.get(39, 5));
    }
}
