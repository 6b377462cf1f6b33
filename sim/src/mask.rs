//! `Mask`: a binary per-pixel label (fluid region, obstacles).

use std::path::Path;

use crate::{Error, Result};

/// A binary mask `[H, W]`, row-major. `true` marks the labelled pixels (fluid, obstacle, ...).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    width: usize,
    height: usize,
    data: Vec<bool>,
}

impl Mask {
    /// A mask with every pixel set to `value`.
    pub fn filled(width: usize, height: usize, value: bool) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// A mask whose pixel `(x, y)` is `f(x, y)`.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> bool) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Reads a mask image (PNG or JPEG, any colour type): a pixel is set where its luma is at
    /// least 128 (and, for images with alpha, where it is also opaque).
    pub fn load(path: &Path) -> Result<Self> {
        let img = formats::image_io::open(path)?.to_luma_alpha8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        let data = img
            .pixels()
            .map(|p| p.0[0] >= 128 && p.0[1] >= 128)
            .collect();
        Ok(Self {
            width: w,
            height: h,
            data,
        })
    }

    /// Writes the mask as an 8-bit PNG (255 = set, 0 = not set).
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let bytes = self
            .data
            .iter()
            .map(|&b| if b { 255u8 } else { 0 })
            .collect();
        let img = image::GrayImage::from_raw(self.width as u32, self.height as u32, bytes)
            .expect("buffer length equals width * height");
        Ok(formats::image_io::save_png(path, &img)?)
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, row-major.
    pub fn as_slice(&self) -> &[bool] {
        &self.data
    }

    /// Whether pixel `(x, y)` is set.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> bool {
        self.data[y * self.width + x]
    }

    /// Whether the integer pixel `(x, y)` lies inside the image and is set.
    #[inline]
    pub fn get_signed(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.get(x as usize, y as usize)
    }

    /// Sets pixel `(x, y)`.
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, value: bool) {
        self.data[y * self.width + x] = value;
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// Checks that the mask is `width x height`; `what` names it in the error.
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

    /// Pixels set in `self` and not in `other` (same size).
    pub fn minus(&self, other: &Mask) -> Mask {
        let data = self
            .data
            .iter()
            .zip(&other.data)
            .map(|(&a, &b)| a && !b)
            .collect();
        Mask {
            width: self.width,
            height: self.height,
            data,
        }
    }

    /// Pixels set in `self` and in `other` (same size).
    pub fn and(&self, other: &Mask) -> Mask {
        let data = self
            .data
            .iter()
            .zip(&other.data)
            .map(|(&a, &b)| a && b)
            .collect();
        Mask {
            width: self.width,
            height: self.height,
            data,
        }
    }

    /// Resizes with nearest lookup (`src = floor(dst * in / out)`).
    pub fn resize_nearest(&self, width: usize, height: usize) -> Mask {
        Mask::from_fn(width, height, |x, y| {
            self.get(
                (x * self.width / width).min(self.width - 1),
                (y * self.height / height).min(self.height - 1),
            )
        })
    }

    /// The bounding rows `(top, bottom)` of the set pixels, inclusive; `None` for an empty mask.
    pub fn row_range(&self) -> Option<(usize, usize)> {
        let rows = |y: &usize| {
            self.data[y * self.width..(y + 1) * self.width]
                .iter()
                .any(|&b| b)
        };
        let top = (0..self.height).find(rows)?;
        let bottom = (0..self.height).rev().find(rows)?;
        Some((top, bottom))
    }
}
