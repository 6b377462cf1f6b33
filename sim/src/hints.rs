//! `Hints`: the user's sparse motion labels, and the dense initial motion they define.
//!
//! The paper (sec. 3.2, "Initial Motion from Interactive Sparse Labeling") fills the fluid region
//! with a Gaussian-weighted average of the K labelled velocities:
//!
//! `v(i, j) = sum_k V_k exp(-d_k^2 / sigma^2) / sum_k exp(-d_k^2 / sigma^2)`
//!
//! with `d_k` the image distance from pixel `(i, j)` to hint k, and zero outside the mask. The
//! official test recipe uses `sigma = H / 5`, which is the default here.

use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{Error, Mask, MotionField, Result};

/// One labelled velocity: position `(x, y)` in image pixels (pixel centres at integers, y down)
/// and velocity `(u, v)` in pixels per frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hint {
    /// Column, pixels.
    pub x: f32,
    /// Row, pixels (down).
    pub y: f32,
    /// Velocity to the right, pixels per frame.
    pub u: f32,
    /// Velocity down, pixels per frame.
    pub v: f32,
}

/// A set of hints, as stored in a hints JSON file:
/// `{"hints": [{"x": .., "y": .., "u": .., "v": ..}], "sigma": ..}` (sigma optional, pixels).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hints {
    /// The labelled velocities.
    pub hints: Vec<Hint>,
    /// The Gaussian width in pixels; `None` means `H / 5` of the image the hints apply to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f32>,
}

impl Hints {
    /// Reads a hints JSON file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| Error::format(path, format!("not a hints file: {e}")))
    }

    /// Writes the hints as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("hints serialise");
        Ok(formats::write_atomic(path, text.as_bytes())?)
    }

    /// Checks the hints against an image of `width x height`: at least one hint, finite values,
    /// every position inside the image and a positive sigma. `what` names the hints in errors.
    pub fn validate(&self, width: usize, height: usize, what: &str) -> Result<()> {
        if self.hints.is_empty() {
            return Err(Error::invalid(what, "no hints (need at least one)"));
        }
        for (k, h) in self.hints.iter().enumerate() {
            if ![h.x, h.y, h.u, h.v].iter().all(|v| v.is_finite()) {
                return Err(Error::invalid(
                    what,
                    format!("hint {k} has a non-finite value"),
                ));
            }
            let inside = h.x >= -0.5
                && h.y >= -0.5
                && h.x <= width as f32 - 0.5
                && h.y <= height as f32 - 0.5;
            if !inside {
                return Err(Error::invalid(
                    what,
                    format!(
                        "hint {k} at ({}, {}) lies outside the {width}x{height} image",
                        h.x, h.y
                    ),
                ));
            }
        }
        if let Some(s) = self.sigma
            && !(s.is_finite() && s > 0.0)
        {
            return Err(Error::invalid(
                what,
                format!("sigma must be positive, got {s}"),
            ));
        }
        Ok(())
    }

    /// The Gaussian width for an image of the given height: the stored sigma or `height / 5`.
    pub fn sigma_for(&self, height: usize) -> f32 {
        self.sigma.unwrap_or(height as f32 / 5.0)
    }

    /// The same hints for the image resized from `from` to `to` (`(width, height)`): positions
    /// and velocities scaled per axis, sigma by the height ratio.
    pub fn rescaled(&self, from: (usize, usize), to: (usize, usize)) -> Hints {
        let sx = to.0 as f32 / from.0 as f32;
        let sy = to.1 as f32 / from.1 as f32;
        // Pixel centres: x' + 0.5 = (x + 0.5) * s.
        let hints = self
            .hints
            .iter()
            .map(|h| Hint {
                x: (h.x + 0.5) * sx - 0.5,
                y: (h.y + 0.5) * sy - 0.5,
                u: h.u * sx,
                v: h.v * sy,
            })
            .collect();
        Hints {
            hints,
            sigma: Some(self.sigma_for(from.1) * sy),
        }
    }

    /// The dense motion inside `mask` (zero outside), pixels per frame. See the module doc.
    ///
    /// The weights are computed relative to the nearest hint, so they never all underflow.
    pub fn densify(&self, mask: &Mask) -> MotionField {
        let (w, h) = (mask.width(), mask.height());
        let sigma = self.sigma_for(h) as f64;
        let inv_s2 = 1.0 / (sigma * sigma);
        let mut out = MotionField::zeros(w, h);
        let rows: Vec<Vec<[f32; 2]>> = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut d2 = vec![0.0f64; self.hints.len()];
                (0..w)
                    .map(|x| {
                        if !mask.get(x, y) {
                            return [0.0, 0.0];
                        }
                        let mut dmin = f64::INFINITY;
                        for (d, hint) in d2.iter_mut().zip(&self.hints) {
                            let (dx, dy) = (x as f64 - hint.x as f64, y as f64 - hint.y as f64);
                            *d = dx * dx + dy * dy;
                            dmin = dmin.min(*d);
                        }
                        let (mut su, mut sv, mut sw) = (0.0, 0.0, 0.0);
                        for (d, hint) in d2.iter().zip(&self.hints) {
                            let wt = (-(d - dmin) * inv_s2).exp();
                            su += wt * hint.u as f64;
                            sv += wt * hint.v as f64;
                            sw += wt;
                        }
                        [(su / sw) as f32, (sv / sw) as f32]
                    })
                    .collect()
            })
            .collect();
        for (y, row) in rows.into_iter().enumerate() {
            for (x, uv) in row.into_iter().enumerate() {
                out.set(x, y, uv);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hint_gives_a_uniform_field_in_the_mask() {
        let mask = Mask::from_fn(40, 30, |x, y| x > 5 && y > 10 && x < 35);
        let hints = Hints {
            hints: vec![Hint {
                x: 20.0,
                y: 20.0,
                u: 1.5,
                v: -0.25,
            }],
            sigma: None,
        };
        let m = hints.densify(&mask);
        for y in 0..30 {
            for x in 0..40 {
                let want = if mask.get(x, y) {
                    [1.5, -0.25]
                } else {
                    [0.0, 0.0]
                };
                assert_eq!(m.get(x, y), want, "pixel ({x}, {y})");
            }
        }
    }

    #[test]
    fn two_hints_blend_with_gaussian_weights() {
        let mask = Mask::filled(101, 50, true);
        let hints = Hints {
            hints: vec![
                Hint {
                    x: 0.0,
                    y: 0.0,
                    u: 1.0,
                    v: 0.0,
                },
                Hint {
                    x: 100.0,
                    y: 0.0,
                    u: -1.0,
                    v: 2.0,
                },
            ],
            sigma: Some(30.0),
        };
        let m = hints.densify(&mask);
        // Midway the two weights are equal.
        let [u, v] = m.get(50, 0);
        assert!(u.abs() < 1e-6 && (v - 1.0).abs() < 1e-6);
        // At x = 20: w0 = exp(-400/900), w1 = exp(-6400/900).
        let (w0, w1) = ((-400.0f64 / 900.0).exp(), (-6400.0f64 / 900.0).exp());
        let want_u = (w0 - w1) / (w0 + w1);
        assert!((m.get(20, 0)[0] as f64 - want_u).abs() < 1e-6);
    }

    #[test]
    fn far_away_pixels_do_not_underflow() {
        let mask = Mask::filled(2000, 3, true);
        let hints = Hints {
            hints: vec![Hint {
                x: 0.0,
                y: 1.0,
                u: 2.0,
                v: 0.0,
            }],
            sigma: Some(1.0),
        };
        assert_eq!(hints.densify(&mask).get(1999, 1), [2.0, 0.0]);
    }

    #[test]
    fn validation_names_the_problem() {
        let ok = Hints {
            hints: vec![Hint {
                x: 3.0,
                y: 4.0,
                u: 1.0,
                v: 0.0,
            }],
            sigma: None,
        };
        assert!(ok.validate(10, 10, "h.json").is_ok());
        let outside = Hints {
            hints: vec![Hint {
                x: 30.0,
                y: 4.0,
                u: 1.0,
                v: 0.0,
            }],
            sigma: None,
        };
        assert!(
            outside
                .validate(10, 10, "h.json")
                .unwrap_err()
                .to_string()
                .contains("outside")
        );
        let empty = Hints {
            hints: vec![],
            sigma: None,
        };
        assert!(
            empty
                .validate(10, 10, "h.json")
                .unwrap_err()
                .to_string()
                .contains("no hints")
        );
        let nan = Hints {
            hints: vec![Hint {
                x: 3.0,
                y: 4.0,
                u: f32::NAN,
                v: 0.0,
            }],
            sigma: None,
        };
        assert!(nan.validate(10, 10, "h.json").is_err());
        let sig = Hints {
            hints: ok.hints.clone(),
            sigma: Some(-1.0),
        };
        assert!(sig.validate(10, 10, "h.json").is_err());
    }

    #[test]
    fn rescaling_scales_positions_velocities_and_sigma() {
        let h = Hints {
            hints: vec![Hint {
                x: 99.5,
                y: 49.5,
                u: 2.0,
                v: 1.0,
            }],
            sigma: None,
        };
        let r = h.rescaled((200, 100), (100, 200));
        assert_eq!(
            r.hints[0],
            Hint {
                x: 49.5,
                y: 99.5,
                u: 1.0,
                v: 2.0
            }
        );
        assert_eq!(r.sigma, Some(40.0));
    }
}
