//! Pre- and post-processing as transformers' `DPTImageProcessor` does for Depth Anything:
//! the target size (keep the aspect ratio by scaling as little as possible, each side a
//! multiple of the patch), an antialiased bicubic resize of the 8-bit image (in the fixed
//! point of torchvision's `resize(..., BICUBIC, antialias=True)` on a `uint8` tensor), `/ 255` and the ImageNet mean and standard deviation; and the bicubic resize of
//! the prediction back to the photo's size.

/// ImageNet mean, RGB.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet standard deviation, RGB.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// transformers' `get_resize_output_image_size` with `keep_aspect_ratio = True` and
/// `ensure_multiple_of = multiple` for a `target x target` size: the side scale closer to 1
/// is used for both sides, each side rounded to a multiple (Python's `round`, half to even).
/// `None` when a side rounds to 0 (an image smaller than one patch at that scale).
pub fn resize_output_size(
    [height, width]: [usize; 2],
    target: usize,
    multiple: usize,
) -> Option<[usize; 2]> {
    let mut scale_h = target as f64 / height as f64;
    let mut scale_w = target as f64 / width as f64;
    if (1.0 - scale_w).abs() < (1.0 - scale_h).abs() {
        scale_h = scale_w;
    } else {
        scale_w = scale_h;
    }
    let side = |v: f64| {
        let q = v / multiple as f64;
        let r = q.round();
        // Python rounds halves to even.
        let r = if (q - q.trunc()).abs() == 0.5 && r % 2.0 != 0.0 {
            r - q.signum()
        } else {
            r
        };
        (r as usize) * multiple
    };
    let (h, w) = (side(scale_h * height as f64), side(scale_w * width as f64));
    (h > 0 && w > 0).then_some([h, w])
}

/// The antialiased resampling taps of one axis (PIL's and PyTorch's `antialias = True`
/// rule; cubic `a = -0.5`), in the fixed point of PyTorch's `uint8` kernels: per output
/// sample, the first input index and the weights as integers of `precision` bits (the most
/// that keep the largest weight in an `i16`).
struct Taps {
    taps: Vec<(usize, Vec<i32>)>,
    precision: u32,
}

fn aa_taps(n_in: usize, n_out: usize) -> Taps {
    let scale = n_in as f64 / n_out as f64;
    let (support, inv) = if scale >= 1.0 {
        (2.0 * scale, 1.0 / scale)
    } else {
        (2.0, 1.0)
    };
    let max_size = support.ceil() as usize * 2 + 1;
    let cubic = |x: f64| {
        let a = -0.5;
        let x = x.abs();
        if x < 1.0 {
            ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0
        } else if x < 2.0 {
            (((x - 5.0) * x + 8.0) * x - 4.0) * a
        } else {
            0.0
        }
    };
    let mut w_max = 0f64;
    let float: Vec<(usize, Vec<f64>)> = (0..n_out)
        .map(|i| {
            let center = scale * (i as f64 + 0.5);
            let lo = ((center - support + 0.5) as i64).max(0) as usize;
            let hi = ((center + support + 0.5) as i64).min(n_in as i64) as usize;
            let size = hi.saturating_sub(lo).min(max_size);
            let mut w: Vec<f64> = (lo..lo + size)
                .map(|j| cubic((j as f64 - center + 0.5) * inv))
                .collect();
            let total: f64 = w.iter().sum();
            if total != 0.0 {
                w.iter_mut().for_each(|v| *v /= total);
            }
            w_max = w.iter().fold(w_max, |m, v| m.max(*v));
            (lo, w)
        })
        .collect();
    let mut precision = 0;
    while precision < 22 && ((0.5 + w_max * f64::from(1u32 << (precision + 1))) as i64) < (1 << 15)
    {
        precision += 1;
    }
    let one = f64::from(1u32 << precision);
    let taps = float
        .into_iter()
        .map(|(lo, w)| {
            let w = w
                .into_iter()
                .map(|v| {
                    let v = v * one;
                    (if v < 0.0 { v - 0.5 } else { v + 0.5 }) as i16 as i32
                })
                .collect();
            (lo, w)
        })
        .collect();
    Taps { taps, precision }
}

/// Resizes an 8-bit interleaved RGB image (`[height, width, 3]`, row-major) to `[h, w]` with
/// the antialiased bicubic filter, horizontally then vertically, each pass in PyTorch's
/// fixed point, rounded and saturated to 8 bits (torchvision's `resize` of a `uint8` tensor).
pub fn resize_rgb8(rgb: &[u8], [height, width]: [usize; 2], [h, w]: [usize; 2]) -> Vec<u8> {
    let apply = |taps: &Taps, at: &dyn Fn(usize) -> u8, lo: usize, weights: &[i32]| {
        let mut s: i32 = 1 << (taps.precision - 1);
        for (k, wk) in weights.iter().enumerate() {
            s += wk * i32::from(at(lo + k));
        }
        (s >> taps.precision).clamp(0, 255) as u8
    };
    let horizontal = if w != width {
        let taps = aa_taps(width, w);
        let mut out = vec![0u8; height * w * 3];
        for y in 0..height {
            for (x, (lo, weights)) in taps.taps.iter().enumerate() {
                for c in 0..3 {
                    let at = |i: usize| rgb[(y * width + i) * 3 + c];
                    out[(y * w + x) * 3 + c] = apply(&taps, &at, *lo, weights);
                }
            }
        }
        out
    } else {
        rgb.to_vec()
    };
    if h == height {
        return horizontal;
    }
    let taps = aa_taps(height, h);
    let mut out = vec![0u8; h * w * 3];
    for (y, (lo, weights)) in taps.taps.iter().enumerate() {
        for x in 0..w {
            for c in 0..3 {
                let at = |i: usize| horizontal[(i * w + x) * 3 + c];
                out[(y * w + x) * 3 + c] = apply(&taps, &at, *lo, weights);
            }
        }
    }
    out
}

/// The network's input for an 8-bit RGB image resized to `[h, w]`: `(v / 255 - mean) / std`
/// per channel, planar.
///
/// # Shapes
/// `rgb [h, w, 3] -> [3, h, w]` (row-major)
pub fn normalise(rgb: &[u8], [h, w]: [usize; 2]) -> Vec<f32> {
    let mut out = vec![0f32; 3 * h * w];
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[c * h * w + i] = (f32::from(px[c]) / 255.0 - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_size_rule_matches_transformers() {
        // The fixture: 240 x 320 at 182 -> 182 x 238; at 518 -> 392 x 518.
        assert_eq!(resize_output_size([240, 320], 182, 14), Some([182, 238]));
        assert_eq!(resize_output_size([240, 320], 518, 14), Some([392, 518]));
        // A side that rounds to nothing.
        assert_eq!(resize_output_size([2000, 3], 14, 14), None);
    }

    #[test]
    fn a_constant_image_stays_constant() {
        let rgb = vec![77u8; 10 * 13 * 3];
        assert!(
            resize_rgb8(&rgb, [10, 13], [7, 21])
                .iter()
                .all(|&v| v == 77)
        );
    }
}
