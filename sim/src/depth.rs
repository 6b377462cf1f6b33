//! Depth of the fluid surface: read from a file, or a ground-plane prior.

use std::path::Path;

use crate::{Camera, Error, Mask, Result};

/// What the values of a depth file mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DepthKind {
    /// Larger = farther (metric or relative depth).
    #[default]
    Depth,
    /// Larger = nearer (inverse depth, as MiDaS-style networks output); depth = 1 / value.
    Disparity,
}

/// A depth map `[H, W]`, row-major, in arbitrary but consistent units (only ratios matter: the
/// simulation's image-space result does not depend on the scale).
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl DepthMap {
    /// A depth map from row-major values.
    pub fn from_vec(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != width * height {
            return Err(Error::invalid(
                "depth",
                format!("{} values do not fill {width}x{height}", data.len()),
            ));
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// A depth map whose value at `(x, y)` is `f(x, y)`.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let data = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Self {
            width,
            height,
            data,
        }
    }

    /// Reads depth from a PNG (8- or 16-bit grey, or colour taken as luma) or a `.npy`
    /// (`[H, W]`, `[1, H, W]` or `[1, 1, H, W]`), interpreting the values as `kind`.
    ///
    /// Values are not validated here; see [`DepthMap::check_positive`].
    pub fn load(path: &Path, kind: DepthKind) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let (w, h, raw) = if ext == "npy" {
            let arr = formats::npy::read_npy(path)?;
            match arr.shape.as_slice() {
                [h, w] | [1, h, w] | [1, 1, h, w] => (*w, *h, arr.data),
                s => {
                    return Err(Error::format(
                        path,
                        format!("depth must be [H,W] or [1,1,H,W], got shape {s:?}"),
                    ));
                }
            }
        } else {
            let img = formats::image_io::open(path)?.to_luma16();
            let (w, h) = (img.width() as usize, img.height() as usize);
            (w, h, img.into_raw().into_iter().map(|v| v as f32).collect())
        };
        let data = match kind {
            DepthKind::Depth => raw,
            DepthKind::Disparity => raw.into_iter().map(|d| 1.0 / d).collect(),
        };
        Ok(Self {
            width: w,
            height: h,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The values, row-major.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Depth at pixel `(x, y)`.
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Checks that the depth is finite and positive at every pixel of `region`; `what` names
    /// the depth in the error.
    pub fn check_positive(&self, region: &Mask, what: &str) -> Result<()> {
        let bad = self
            .data
            .iter()
            .zip(region.as_slice())
            .position(|(&d, &r)| r && !(d.is_finite() && d > 0.0));
        if let Some(i) = bad {
            return Err(Error::invalid(
                what,
                format!(
                    "depth {} at pixel ({}, {}) inside the fluid region (depth must be finite and positive)",
                    self.data[i],
                    i % self.width,
                    i / self.width
                ),
            ));
        }
        Ok(())
    }

    /// Resamples to `width x height` (bilinear, pixel centres aligned). Depth maps from monocular
    /// networks are often smaller than the photo; the aspect ratio must agree within 2%.
    pub fn resized_to(&self, width: usize, height: usize, what: &str) -> Result<Self> {
        if self.width == width && self.height == height {
            return Ok(self.clone());
        }
        let (a, b) = (
            self.width as f64 / self.height as f64,
            width as f64 / height as f64,
        );
        if (a / b - 1.0).abs() > 0.02 {
            return Err(Error::SizeMismatch {
                what: format!("{what} (aspect ratio differs from the image)"),
                got_w: self.width,
                got_h: self.height,
                want_w: width,
                want_h: height,
            });
        }
        Ok(self.resampled_to(width, height))
    }

    /// Resamples to `width x height` (bilinear, pixel centres aligned) whatever the aspect
    /// ratio (for a working size that stretches the photo as well).
    pub fn resampled_to(&self, width: usize, height: usize) -> Self {
        if self.width == width && self.height == height {
            return self.clone();
        }
        let data =
            crate::resample::bilinear_plane(&self.data, self.width, self.height, width, height);
        Self {
            width,
            height,
            data,
        }
    }

    /// The ground-plane prior used when no depth is given: the fluid is a horizontal plane below a
    /// camera (the [`Camera`] of the image, pitched so that the horizon lies half the fluid
    /// region's height above its top row). Then `depth(y) = fy / (y - y_h)` (unit distance to
    /// the plane), which is a plane in camera space, and the farthest fluid row is 3x as far as
    /// the nearest one: a mild perspective, for photos without a depth map.
    pub fn ground_plane(region: &Mask, camera: &Camera) -> Self {
        let (top, bottom) = region
            .row_range()
            .unwrap_or((0, region.height().saturating_sub(1)));
        let horizon = top as f64 - 0.5 * (bottom - top) as f64 - 1.0;
        Self::from_fn(region.width(), region.height(), |_, y| {
            (camera.fy / (y as f64 - horizon).max(1e-3)) as f32
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disparity_inverts_and_bad_depth_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npy");
        formats::npy::write_npy(&p, &[2, 2], &[1.0, 2.0, 4.0, 0.0]).unwrap();
        let d = DepthMap::load(&p, DepthKind::Disparity).unwrap();
        assert_eq!(&d.as_slice()[..3], &[1.0, 0.5, 0.25]);
        let all = Mask::filled(2, 2, true);
        let err = d.check_positive(&all, "d.npy").unwrap_err().to_string();
        assert!(err.contains("d.npy") && err.contains("(1, 1)"), "{err}");
        // Outside the region, bad depth does not matter.
        let part = Mask::from_fn(2, 2, |x, y| x + y < 2);
        assert!(d.check_positive(&part, "d.npy").is_ok());
    }

    #[test]
    fn ground_plane_is_nearer_at_the_bottom() {
        let region = Mask::from_fn(64, 48, |_, y| y >= 16);
        let cam = Camera::for_image(64, 48);
        let d = DepthMap::ground_plane(&region, &cam);
        assert!(d.get(10, 47) < d.get(10, 16));
        let ratio = d.get(10, 16) / d.get(10, 47);
        assert!((ratio - 3.0).abs() < 0.3, "far/near ratio {ratio}");
    }
}
