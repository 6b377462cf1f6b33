//! Monocular depth of a photo with Depth Anything ([`model::depth`]): the relative inverse
//! depth the network predicts, as a [`sim::DepthMap`] for the surface simulation, and written
//! as `.npy`, a 16-bit PNG or a coloured picture.

use std::path::Path;

use burn::prelude::*;
use image::RgbImage;
use model::depth::DepthAnything;
use sim::DepthMap;

use crate::{Error, Result};

/// Relative inverse depth (larger = nearer, the network's own scale) of a photo.
#[derive(Clone, Debug, PartialEq)]
pub struct Disparity {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Row-major values, `[height, width]`.
    pub data: Vec<f32>,
}

/// The share of the largest disparity below which a disparity is clamped before it is
/// inverted to depth: the network's zeros (sky, far water) become a finite far depth,
/// 1000 times the nearest.
pub const DISPARITY_FLOOR: f32 = 1e-3;

impl Disparity {
    /// Runs `net` on `photo` at the processor's target `size` (518 for the released models)
    /// and resizes the prediction back to the photo's size.
    pub fn estimate(
        net: &DepthAnything,
        photo: &RgbImage,
        size: usize,
        device: &Device,
    ) -> Result<Self> {
        let (w, h) = (photo.width() as usize, photo.height() as usize);
        let data = net.predict(photo.as_raw(), [h, w], size, device)?;
        if data.iter().any(|v| !v.is_finite()) {
            return Err(Error::Options(
                "the depth network's prediction is not finite (broken weights?)".into(),
            ));
        }
        Ok(Self {
            width: w,
            height: h,
            data,
        })
    }

    /// Depth for the surface simulation (larger = farther): `1 / max(d, floor)` with the
    /// floor at [`DISPARITY_FLOOR`] of the largest value, as `--depth-kind disparity` reads a
    /// file (which takes `1 / d`).
    pub fn to_depth(&self) -> Result<DepthMap> {
        let top = self.data.iter().fold(0f32, |m, v| m.max(*v));
        let floor = if top > 0.0 {
            top * DISPARITY_FLOOR
        } else {
            1.0
        };
        let data = self.data.iter().map(|d| 1.0 / d.max(floor)).collect();
        Ok(DepthMap::from_vec(self.width, self.height, data)?)
    }

    /// Writes `.npy` (float32 `[H, W]`, the values as predicted) or `.png` (16-bit grey,
    /// normalised: the smallest value 0, the largest 65535), atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let ext = extension(path);
        match ext.as_str() {
            "npy" => Ok(formats::npy::write_npy(
                path,
                &[self.height, self.width],
                &self.data,
            )?),
            "png" => {
                let (lo, hi) = self.range();
                let span = if hi > lo { hi - lo } else { 1.0 };
                let px: Vec<u16> = self
                    .data
                    .iter()
                    .map(|v| (((v - lo) / span) * 65535.0).round() as u16)
                    .collect();
                let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(
                    self.width as u32,
                    self.height as u32,
                    px,
                )
                .expect("the size matches");
                Ok(formats::image_io::save_png(path, &img)?)
            }
            _ => Err(Error::Output {
                path: path.into(),
                reason: "the depth is written as .npy or .png".into(),
            }),
        }
    }

    /// A coloured picture (viridis: dark far, yellow near), normalised as [`Self::write`]'s
    /// PNG.
    pub fn picture(&self) -> RgbImage {
        use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
        let (lo, hi) = self.range();
        let hi = if hi > lo { hi } else { lo + 1.0 };
        let mut img = RgbImage::new(self.width as u32, self.height as u32);
        for (px, v) in img.pixels_mut().zip(&self.data) {
            let c = ViridisRGB.get_color_normalized(*v, lo, hi);
            *px = image::Rgb([c.0, c.1, c.2]);
        }
        img
    }

    /// The smallest and the largest value.
    pub fn range(&self) -> (f32, f32) {
        self.data
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(*v), hi.max(*v))
            })
    }
}

/// The lower-case extension of `path`.
pub(crate) fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeros_become_a_finite_far_depth() {
        let d = Disparity {
            width: 3,
            height: 1,
            data: vec![0.0, 1.0, 2.0],
        };
        let depth = d.to_depth().unwrap();
        for (x, want) in [(0, 500.0), (1, 1.0), (2, 0.5)] {
            assert!(
                (depth.get(x, 0) - want).abs() < 1e-3,
                "{x}: {}",
                depth.get(x, 0)
            );
        }
    }
}
