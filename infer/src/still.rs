//! The still photo I0: loaded from PNG/JPEG (8-bit) or from a float `.npy`, resized as the
//! official test script does (`torchvision Resize` on a PIL image: PIL bilinear, antialiased).

use std::path::Path;

use burn::prelude::*;

use crate::{Error, Result};

/// A still RGB image, planar `[3, H, W]`, values in [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Still {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `3 * H * W` values in [0, 1], planar.
    pub rgb: Vec<f32>,
    /// Whether the values are 8-bit levels (`k / 255`): resizing then rounds like PIL does.
    pub quantized: bool,
}

impl Still {
    /// From an 8-bit image.
    pub fn from_image(img: &image::RgbImage) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let mut rgb = vec![0.0; 3 * w * h];
        for (i, p) in img.pixels().enumerate() {
            for c in 0..3 {
                rgb[c * w * h + i] = p[c] as f32 / 255.0;
            }
        }
        Self {
            width: w,
            height: h,
            rgb,
            quantized: true,
        }
    }

    /// Loads a PNG/JPEG, or a `.npy` float32 `[3, H, W]` (or `[1, 3, H, W]`) in [0, 1] (for exact
    /// comparisons without 8-bit quantisation).
    pub fn load(path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Input {
            path: path.to_path_buf(),
            reason,
        };
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("npy"))
        {
            let arr = formats::npy::read_npy(path).map_err(|e| bad(e.reason()))?;
            let (h, w) = match arr.shape.as_slice() {
                [3, h, w] | [1, 3, h, w] => (*h, *w),
                s => {
                    return Err(bad(format!(
                        "image array has shape {s:?}, expected [3, H, W] in [0, 1]"
                    )));
                }
            };
            if let Some(v) = arr
                .data
                .iter()
                .find(|v| !v.is_finite() || **v < -1e-3 || **v > 1.0 + 1e-3)
            {
                return Err(bad(format!("image values must be in [0, 1], found {v}")));
            }
            if w == 0 || h == 0 {
                return Err(bad("empty image".into()));
            }
            return Ok(Self {
                width: w,
                height: h,
                rgb: arr.data,
                quantized: false,
            });
        }
        let img = formats::image_io::open_rgb(path).map_err(|e| bad(e.reason()))?;
        Ok(Self::from_image(&img))
    }

    /// Resized to `width x height` as PIL's bilinear `resize` (antialiased triangle filter,
    /// horizontal pass then vertical, each rounded to 8 bits when the image is 8-bit).
    pub fn resized(&self, width: usize, height: usize) -> Self {
        if (width, height) == (self.width, self.height) {
            return self.clone();
        }
        let plane = self.width * self.height;
        let mut rgb = Vec::with_capacity(3 * width * height);
        for c in 0..3 {
            let src = &self.rgb[c * plane..(c + 1) * plane];
            let mut tmp = resample_axis(src, self.width, self.height, width, true);
            if self.quantized {
                quantize(&mut tmp);
            }
            let mut out = resample_axis(&tmp, width, self.height, height, false);
            if self.quantized {
                quantize(&mut out);
            }
            rgb.extend(out);
        }
        Self {
            width,
            height,
            rgb,
            quantized: self.quantized,
        }
    }

    /// As a `[1, 3, H, W]` tensor in [-1, 1] (the networks' input).
    pub fn tensor(&self, device: &Device) -> Tensor<4> {
        let data = self.rgb.iter().map(|v| v * 2.0 - 1.0).collect();
        model::tensor_from_vec(data, [1, 3, self.height, self.width], device)
    }

    /// As an 8-bit image.
    pub fn to_image(&self) -> image::RgbImage {
        crate::output::planar_to_image(&self.rgb, self.width, self.height)
    }
}

fn quantize(v: &mut [f32]) {
    v.iter_mut()
        .for_each(|x| *x = (*x * 255.0).round().clamp(0.0, 255.0) / 255.0);
}

/// PIL's `ImagingResampleHorizontal/Vertical` with the bilinear (triangle) filter: support
/// `max(in/out, 1)`, centre `(i + 0.5) * in/out`, normalised weights.
fn resample_axis(src: &[f32], w: usize, h: usize, out: usize, horizontal: bool) -> Vec<f32> {
    let input = if horizontal { w } else { h };
    let scale = input as f64 / out as f64;
    let filterscale = scale.max(1.0);
    let support = filterscale;
    let taps: Vec<(usize, Vec<f32>)> = (0..out)
        .map(|i| {
            let center = (i as f64 + 0.5) * scale;
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(input as i64) as usize;
            let mut k: Vec<f64> = (xmin..xmax)
                .map(|x| {
                    let d = ((x as f64 - center + 0.5) / filterscale).abs();
                    if d < 1.0 { 1.0 - d } else { 0.0 }
                })
                .collect();
            let sum: f64 = k.iter().sum();
            if sum > 0.0 {
                k.iter_mut().for_each(|v| *v /= sum);
            }
            (xmin, k.into_iter().map(|v| v as f32).collect())
        })
        .collect();
    if horizontal {
        let mut dst = vec![0.0; out * h];
        for y in 0..h {
            let row = &src[y * w..(y + 1) * w];
            for (x, (x0, k)) in taps.iter().enumerate() {
                dst[y * out + x] = k.iter().enumerate().map(|(j, wt)| wt * row[x0 + j]).sum();
            }
        }
        dst
    } else {
        let mut dst = vec![0.0; w * out];
        for (y, (y0, k)) in taps.iter().enumerate() {
            for (j, wt) in k.iter().enumerate() {
                let row = &src[(y0 + j) * w..(y0 + j + 1) * w];
                for x in 0..w {
                    dst[y * w + x] += wt * row[x];
                }
            }
        }
        dst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_keeps_constants_and_means() {
        let s = Still {
            width: 7,
            height: 5,
            rgb: vec![0.25; 105],
            quantized: false,
        };
        let r = s.resized(3, 11);
        assert!(r.rgb.iter().all(|v| (v - 0.25).abs() < 1e-6));
        // A 2x box downscale of a ramp gives the pair means (the triangle filter at scale 2
        // spans 4 inputs with weights 1/8, 3/8, 3/8, 1/8).
        let ramp: Vec<f32> = (0..8).map(|x| x as f32 / 8.0).collect();
        let out = resample_axis(&ramp, 8, 1, 4, true);
        assert!((out[1] - (2.5 / 8.0)).abs() < 1e-6, "{out:?}");
    }
}
