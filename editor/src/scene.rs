//! What the page sends: the user's mask, hints and obstacles, validated against the photo.

use base64::Engine;
use serde::Deserialize;
use sim::{Hint, Hints, Mask};

use crate::ApiError;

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
}

fn bad(msg: impl Into<String>) -> ApiError {
    ApiError::bad_request(msg)
}

/// Decodes a PNG mask (data URL or base64) of `width x height`.
pub fn decode_mask(data: &str, width: usize, height: usize) -> Result<Mask, ApiError> {
    let b64 = data.split_once(";base64,").map(|(_, b)| b).unwrap_or(data);
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(b64.trim())
        .map_err(|e| bad(format!("mask: not base64 ({e})")))?;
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

fn rasterise(obstacles: &[Obstacle], width: usize, height: usize) -> Result<Mask, ApiError> {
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
                for py in 0..height {
                    for px in 0..width {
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
                for py in 0..height {
                    for px in 0..width {
                        let (x, y) = (px as f32 + 0.5, py as f32 + 0.5);
                        let mut inside = false;
                        for k in 0..points.len() {
                            let (a, b) = (points[k], points[(k + 1) % points.len()]);
                            if (a[1] > y) != (b[1] > y)
                                && x < a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
                            {
                                inside = !inside;
                            }
                        }
                        if inside {
                            m.set(px, py, true);
                        }
                    }
                }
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
        Ok(CheckedScene {
            mask,
            hints,
            obstacles,
            simulation,
            options,
        })
    }
}
