//! What the page sends: the user's mask, hints and obstacles, validated against the photo.

use serde::Deserialize;
use sim::{Hint, Hints, Mask};

use crate::ApiError;
use crate::layers::{CheckedLayers, SceneObject, SceneTexture, base64_bytes};

/// An obstacle drawn in the page, in pixels of the photo.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Obstacle {
    /// A disc.
    Disc {
        /// Centre x.
        x: f32,
        /// Centre y.
        y: f32,
        /// Radius.
        r: f32,
    },
    /// A polygon `[[x, y], ...]`.
    Polygon {
        /// Vertices.
        points: Vec<[f32; 2]>,
    },
}

/// The simulation parameters the page exposes.
#[derive(Clone, Debug, Deserialize)]
#[serde(default)]
pub struct SimChoice {
    /// `none`, `2d` or `surface`.
    pub sim: String,
    /// Simulation steps.
    pub steps: usize,
    /// Weak-incompressibility factor in (0, 1].
    pub incompressibility: f32,
}

impl Default for SimChoice {
    fn default() -> Self {
        Self {
            sim: "surface".into(),
            steps: 60,
            incompressibility: 0.75,
        }
    }
}

/// A scene from the page.
#[derive(Clone, Debug, Deserialize)]
pub struct Scene {
    /// The fluid mask: a PNG (data URL or plain base64) of the photo's size, white = fluid.
    pub mask: String,
    /// Hints in pixels of the photo, velocities in pixels per frame.
    pub hints: Vec<Hint>,
    /// Gaussian width of the hints, pixels [default H / 5].
    #[serde(default)]
    pub sigma: Option<f32>,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// The simulation.
    #[serde(default, flatten)]
    pub sim: SimChoice,
    /// Objects inserted into the photo (solid for the water, drawn over every frame).
    #[serde(default)]
    pub objects: Vec<SceneObject>,
    /// A replacement texture of the background layer (the checkpoint renderer only).
    #[serde(default)]
    pub background_texture: Option<SceneTexture>,
    /// A replacement texture of the fluid layer (the checkpoint renderer only).
    #[serde(default)]
    pub fluid_texture: Option<SceneTexture>,
}

/// A scene checked and decoded.
pub struct CheckedScene {
    /// The fluid mask.
    pub mask: Mask,
    /// The hints.
    pub hints: Hints,
    /// The obstacles as a mask (`None` when there are none).
    pub obstacles: Option<Mask>,
    /// The simulation.
    pub simulation: sim::Simulation,
    /// Its options.
    pub options: sim::SimOptions,
    /// Inserted objects and layer textures.
    pub layers: CheckedLayers,
}

fn bad(msg: impl Into<String>) -> ApiError {
    ApiError::bad_request(msg)
}

/// Decodes a PNG mask (data URL or base64) of `width x height`.
pub fn decode_mask(data: &str, width: usize, height: usize) -> Result<Mask, ApiError> {
    let bytes = base64_bytes(data, "mask")?;
    let img =
        image::load_from_memory(&bytes).map_err(|e| bad(format!("mask: not an image ({e})")))?;
    if (img.width() as usize, img.height() as usize) != (width, height) {
        return Err(bad(format!(
            "mask is {}x{} but the photo is {width}x{height}",
            img.width(),
            img.height()
        )));
    }
    let luma = img.to_luma_alpha8();
    Ok(Mask::from_fn(width, height, |x, y| {
        let p = luma.get_pixel(x as u32, y as u32);
        p[0] >= 128 && p[1] >= 128
    }))
}

/// The most obstacles a scene may hold.
pub const MAX_OBSTACLES: usize = 256;

/// The most points an obstacle polygon may have (a hand-drawn outline needs far fewer).
pub const MAX_POLYGON_POINTS: usize = 10_000;

/// Sets the pixels whose centres lie inside the polygon (even-odd rule), one scanline at a
/// time: `O(H N log N)` for N points instead of a test of every pixel against every edge.
fn fill_polygon(m: &mut Mask, points: &[[f32; 2]]) {
    let (width, height) = (m.width(), m.height());
    let mut crossings = Vec::new();
    for py in 0..height {
        let y = py as f32 + 0.5;
        crossings.clear();
        for k in 0..points.len() {
            let (a, b) = (points[k], points[(k + 1) % points.len()]);
            if (a[1] > y) != (b[1] > y) {
                crossings.push(a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]));
            }
        }
        crossings.sort_unstable_by(f32::total_cmp);
        // A pixel centre x is inside when an odd number of crossings lie at or left of it:
        // x in [c_2j, c_2j+1).
        for pair in crossings.chunks_exact(2) {
            let first = (pair[0] - 0.5).ceil().max(0.0);
            let end = (pair[1] - 0.5).ceil().min(width as f32);
            if first < end {
                for px in first as usize..end as usize {
                    m.set(px, py, true);
                }
            }
        }
    }
}

fn rasterise(obstacles: &[Obstacle], width: usize, height: usize) -> Result<Mask, ApiError> {
    if obstacles.len() > MAX_OBSTACLES {
        return Err(bad(format!(
            "{} obstacles: at most {MAX_OBSTACLES} are allowed",
            obstacles.len()
        )));
    }
    let mut m = Mask::filled(width, height, false);
    for (i, o) in obstacles.iter().enumerate() {
        match o {
            Obstacle::Disc { x, y, r } => {
                if !(x.is_finite() && y.is_finite() && r.is_finite() && *r > 0.0) {
                    return Err(bad(format!(
                        "obstacle {i}: a disc needs finite x, y and a positive r"
                    )));
                }
                if *x < 0.0 || *y < 0.0 || *x >= width as f32 || *y >= height as f32 {
                    return Err(bad(format!(
                        "obstacle {i}: centre ({x}, {y}) is outside the {width}x{height} photo"
                    )));
                }
                // Only the disc's bounding box is visited.
                let rows =
                    (y - r).floor().max(0.0) as usize..((y + r).ceil() as usize + 1).min(height);
                let cols =
                    (x - r).floor().max(0.0) as usize..((x + r).ceil() as usize + 1).min(width);
                for py in rows {
                    for px in cols.clone() {
                        if (px as f32 - x).powi(2) + (py as f32 - y).powi(2) <= r * r {
                            m.set(px, py, true);
                        }
                    }
                }
            }
            Obstacle::Polygon { points } => {
                if points.len() < 3
                    || points
                        .iter()
                        .any(|p| !p[0].is_finite() || !p[1].is_finite())
                {
                    return Err(bad(format!(
                        "obstacle {i}: a polygon needs at least 3 finite points"
                    )));
                }
                if points.len() > MAX_POLYGON_POINTS {
                    return Err(bad(format!(
                        "obstacle {i}: a polygon of {} points; at most {MAX_POLYGON_POINTS} are allowed",
                        points.len()
                    )));
                }
                fill_polygon(&mut m, points);
            }
        }
    }
    Ok(m)
}

impl Scene {
    /// Checks everything against a `width x height` photo.
    pub fn check(&self, width: usize, height: usize) -> Result<CheckedScene, ApiError> {
        let mask = decode_mask(&self.mask, width, height)?;
        if mask.count() == 0 {
            return Err(bad("the fluid mask is empty: paint the water first"));
        }
        let hints = Hints {
            hints: self.hints.clone(),
            sigma: self.sigma,
        };
        hints
            .validate(width, height, "hints")
            .map_err(|e| bad(e.to_string()))?;
        let obstacles = if self.obstacles.is_empty() {
            None
        } else {
            Some(rasterise(&self.obstacles, width, height)?)
        };
        let simulation = match self.sim.sim.as_str() {
            "none" => sim::Simulation::None,
            "2d" => sim::Simulation::Grid2d,
            "surface" => sim::Simulation::Surface,
            other => {
                return Err(bad(format!(
                    "sim must be none, 2d or surface, got '{other}'"
                )));
            }
        };
        if self.sim.steps > 500 {
            return Err(bad("steps must be at most 500"));
        }
        let options = sim::SimOptions {
            steps: self.sim.steps,
            incompressibility: self.sim.incompressibility,
            ..Default::default()
        };
        options.validate().map_err(|e| bad(e.to_string()))?;
        let layers = CheckedLayers::check(
            &self.objects,
            self.background_texture.as_ref(),
            self.fluid_texture.as_ref(),
            (width, height),
        )?;
        Ok(CheckedScene {
            mask,
            hints,
            obstacles,
            simulation,
            options,
            layers,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition: every pixel centre tested against every edge (even-odd rule).
    fn brute_force(points: &[[f32; 2]], width: usize, height: usize) -> Mask {
        Mask::from_fn(width, height, |px, py| {
            let (x, y) = (px as f32 + 0.5, py as f32 + 0.5);
            let mut inside = false;
            for k in 0..points.len() {
                let (a, b) = (points[k], points[(k + 1) % points.len()]);
                if (a[1] > y) != (b[1] > y) && x < a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
                {
                    inside = !inside;
                }
            }
            inside
        })
    }

    #[test]
    fn scanline_fill_equals_the_per_pixel_test() {
        let star: Vec<[f32; 2]> = (0..14)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 14.0;
                let r = if k % 2 == 0 { 30.0 } else { 11.5 };
                [33.3 + r * a.cos(), 27.7 + r * a.sin()]
            })
            .collect();
        let shapes: Vec<Vec<[f32; 2]>> = vec![
            star,
            // Partly outside the photo, self-intersecting.
            vec![[-10.0, -5.0], [70.0, 40.0], [70.0, -3.0], [-4.0, 61.0]],
            vec![[2.5, 2.5], [9.5, 2.5], [9.5, 9.5], [2.5, 9.5]],
        ];
        for points in shapes {
            let mut m = Mask::filled(64, 48, false);
            fill_polygon(&mut m, &points);
            let want = brute_force(&points, 64, 48);
            assert!(m.count() > 0);
            for y in 0..48 {
                for x in 0..64 {
                    assert_eq!(
                        m.get(x, y),
                        want.get(x, y),
                        "pixel ({x}, {y}) of {points:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn polygons_with_too_many_points_are_refused_quickly() {
        let points: Vec<[f32; 2]> = (0..100_000)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 100_000.0;
                [500.0 + 300.0 * a.cos(), 400.0 + 300.0 * a.sin()]
            })
            .collect();
        let t = std::time::Instant::now();
        let err = rasterise(&[Obstacle::Polygon { points }], 1024, 768).unwrap_err();
        assert!(err.message.contains("at most"), "{}", err.message);
        assert!(t.elapsed().as_secs_f64() < 1.0);
        let ok: Vec<[f32; 2]> = (0..MAX_POLYGON_POINTS)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / MAX_POLYGON_POINTS as f32;
                [500.0 + 300.0 * a.cos(), 400.0 + 300.0 * a.sin()]
            })
            .collect();
        let t = std::time::Instant::now();
        let m = rasterise(&[Obstacle::Polygon { points: ok }], 1024, 768).unwrap();
        assert!(m.count() > 250_000);
        assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
    }
}
