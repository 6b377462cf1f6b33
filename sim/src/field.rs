//! `MotionField`: a dense 2D flow, the currency of the whole pipeline.

use crate::{Error, Mask, Result};

/// A dense motion field `M` of shape `[2, H, W]` in f32.
///
/// Channel 0 is u (x, to the right), channel 1 is v (y, down), both in **pixels per frame at the
/// resolution of this field**. Stored planar: all of u (row-major), then all of v.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionField {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl MotionField {
    /// A field of zeros.
    pub fn zeros(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; 2 * width * height],
        }
    }

    /// A field from planar data `[u..., v...]` of length `2 * width * height`.
    pub fn from_planar(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != 2 * width * height {
            return Err(Error::invalid(
                "motion field",
                format!("{} values do not fill 2x{height}x{width}", data.len()),
            ));
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// A field whose value at every pixel is `f(x, y)`.
    pub fn from_fn(
        width: usize,
        height: usize,
        mut f: impl FnMut(usize, usize) -> [f32; 2],
    ) -> Self {
        let mut out = Self::zeros(width, height);
        for y in 0..height {
            for x in 0..width {
                out.set(x, y, f(x, y));
            }
        }
        out
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The planar data `[u..., v...]`.
    pub fn as_planar(&self) -> &[f32] {
        &self.data
    }

    /// The planar data, mutable.
    pub fn as_planar_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Consumes the field and returns its planar data.
    pub fn into_planar(self) -> Vec<f32> {
        self.data
    }

    /// The u plane (row-major `[H, W]`).
    pub fn u(&self) -> &[f32] {
        &self.data[..self.width * self.height]
    }

    /// The v plane (row-major `[H, W]`).
    pub fn v(&self) -> &[f32] {
        &self.data[self.width * self.height..]
    }

    /// Both planes, mutable.
    pub fn planes_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        self.data.split_at_mut(self.width * self.height)
    }

    /// `[u, v]` at pixel `(x, y)`.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> [f32; 2] {
        let i = y * self.width + x;
        [self.data[i], self.data[self.width * self.height + i]]
    }

    /// Sets `[u, v]` at pixel `(x, y)`.
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, uv: [f32; 2]) {
        let n = self.width * self.height;
        let i = y * self.width + x;
        self.data[i] = uv[0];
        self.data[n + i] = uv[1];
    }

    /// Checks that the field is `width x height`; `what` names it in the error.
    pub fn check_size(&self, width: usize, height: usize, what: &str) -> Result<()> {
        if self.width != width || self.height != height {
            return Err(Error::SizeMismatch {
                what: what.to_string(),
                got_w: self.width,
                got_h: self.height,
                want_w: width,
                want_h: height,
            });
        }
        Ok(())
    }

    /// Checks that every value is finite; `what` names the field in the error.
    pub fn check_finite(&self, what: &str) -> Result<()> {
        if let Some(i) = self.data.iter().position(|v| !v.is_finite()) {
            let n = self.width * self.height;
            let (c, p) = (i / n, i % n);
            return Err(Error::invalid(
                what,
                format!(
                    "non-finite value {} in channel {} at pixel ({}, {})",
                    self.data[i],
                    if c == 0 { "u" } else { "v" },
                    p % self.width,
                    p / self.width
                ),
            ));
        }
        Ok(())
    }

    /// Speed `sqrt(u^2 + v^2)` at every pixel (row-major `[H, W]`), pixels per frame.
    pub fn speed(&self) -> Vec<f32> {
        self.u()
            .iter()
            .zip(self.v())
            .map(|(u, v)| (u * u + v * v).sqrt())
            .collect()
    }

    /// Largest speed, pixels per frame; NaN when any vector has a NaN component (`f32::max`
    /// alone would skip it and report the largest of the others).
    pub fn max_speed(&self) -> f32 {
        self.speed()
            .into_iter()
            .fold(0.0, |m, s| if s > m || s.is_nan() { s } else { m })
    }

    /// Mean speed over the pixels of `mask` (over all pixels when `None`), pixels per frame.
    pub fn mean_speed(&self, mask: Option<&Mask>) -> f32 {
        let speed = self.speed();
        let (sum, count) = speed
            .iter()
            .enumerate()
            .fold((0.0f64, 0usize), |(s, c), (i, &v)| {
                if mask.is_none_or(|m| m.as_slice()[i]) {
                    (s + v as f64, c + 1)
                } else {
                    (s, c)
                }
            });
        if count == 0 {
            0.0
        } else {
            (sum / count as f64) as f32
        }
    }

    /// Sets the motion to zero wherever `keep` is false.
    pub fn restrict_to(&mut self, keep: &Mask) {
        let n = self.width * self.height;
        for (i, &k) in keep.as_slice().iter().enumerate().take(n) {
            if !k {
                self.data[i] = 0.0;
                self.data[n + i] = 0.0;
            }
        }
    }

    /// Multiplies u by `su` and v by `sv`.
    pub fn scale(&mut self, su: f32, sv: f32) {
        let (u, v) = self.planes_mut();
        u.iter_mut().for_each(|x| *x *= su);
        v.iter_mut().for_each(|x| *x *= sv);
    }

    /// Resizes to `width x height` with nearest lookup (`src = floor(dst * in / out)`, as
    /// PyTorch's default `interpolate`) and scales u and v by the per-axis size ratios, so the
    /// result is in pixels per frame at the new resolution.
    pub fn resize_nearest(&self, width: usize, height: usize) -> Self {
        let (sx, sy) = (
            width as f32 / self.width as f32,
            height as f32 / self.height as f32,
        );
        let mut out = MotionField::from_fn(width, height, |x, y| {
            let xs = (x * self.width / width).min(self.width - 1);
            let ys = (y * self.height / height).min(self.height - 1);
            self.get(xs, ys)
        });
        out.scale(sx, sy);
        out
    }

    /// Resizes to `width x height` with bilinear interpolation (pixel centres aligned, i.e.
    /// `align_corners = false`) and scales u and v by the per-axis size ratios.
    pub fn resize_bilinear(&self, width: usize, height: usize) -> Self {
        let (sx, sy) = (
            width as f32 / self.width as f32,
            height as f32 / self.height as f32,
        );
        let u = crate::resample::bilinear_plane(self.u(), self.width, self.height, width, height);
        let v = crate::resample::bilinear_plane(self.v(), self.width, self.height, width, height);
        let mut data = u;
        data.extend(v);
        let mut out = MotionField {
            width,
            height,
            data,
        };
        out.scale(sx, sy);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_speed_is_nan_when_a_vector_is_nan() {
        let field = |u1: f32| MotionField::from_planar(2, 1, vec![3.0, u1, 4.0, 0.0]).unwrap();
        assert_eq!(field(1.0).max_speed(), 5.0);
        assert!(field(f32::NAN).max_speed().is_nan());
        assert_eq!(field(f32::INFINITY).max_speed(), f32::INFINITY);
    }
}
