//! Resampling of single-channel planes.

/// Bilinear resize of a row-major `[h, w]` plane to `[oh, ow]`, pixel centres aligned
/// (`align_corners = false`, no antialiasing), borders clamped.
pub fn bilinear_plane(src: &[f32], w: usize, h: usize, ow: usize, oh: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(ow * oh);
    let (sx, sy) = (w as f32 / ow as f32, h as f32 / oh as f32);
    for y in 0..oh {
        let fy = ((y as f32 + 0.5) * sy - 0.5).max(0.0);
        let y0 = (fy.floor() as usize).min(h - 1);
        let y1 = (y0 + 1).min(h - 1);
        let ty = fy - y0 as f32;
        for x in 0..ow {
            let fx = ((x as f32 + 0.5) * sx - 0.5).max(0.0);
            let x0 = (fx.floor() as usize).min(w - 1);
            let x1 = (x0 + 1).min(w - 1);
            let tx = fx - x0 as f32;
            let top = src[y0 * w + x0] * (1.0 - tx) + src[y0 * w + x1] * tx;
            let bot = src[y1 * w + x0] * (1.0 - tx) + src[y1 * w + x1] * tx;
            out.push(top * (1.0 - ty) + bot * ty);
        }
    }
    out
}

/// Samples a row-major `[h, w]` plane bilinearly at the continuous pixel position `(x, y)`
/// (pixel centres at integers), using only the pixels where `valid` is true; `None` when no valid
/// pixel is among the four neighbours.
pub fn sample_masked(
    plane: &[f32],
    valid: &[bool],
    w: usize,
    h: usize,
    x: f64,
    y: f64,
) -> Option<f64> {
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (tx, ty) = (x - x0 as f64, y - y0 as f64);
    let taps = [
        (x0, y0, (1.0 - tx) * (1.0 - ty)),
        (x1, y0, tx * (1.0 - ty)),
        (x0, y1, (1.0 - tx) * ty),
        (x1, y1, tx * ty),
    ];
    let (mut sum, mut wsum) = (0.0, 0.0);
    for (px, py, wt) in taps {
        let i = py * w + px;
        if valid[i] && wt > 0.0 {
            sum += wt * plane[i] as f64;
            wsum += wt;
        }
    }
    if wsum > 1e-12 {
        return Some(sum / wsum);
    }
    // All weight sat on invalid taps: fall back to any valid neighbour.
    taps.iter()
        .find(|t| valid[t.1 * w + t.0])
        .map(|t| plane[t.1 * w + t.0] as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_resize_is_exact() {
        let src: Vec<f32> = (0..12).map(|i| i as f32).collect();
        assert_eq!(bilinear_plane(&src, 4, 3, 4, 3), src);
    }

    #[test]
    fn upsampling_a_ramp_keeps_it_linear_inside() {
        let src: Vec<f32> = (0..4).map(|i| i as f32).collect();
        let out = bilinear_plane(&src, 4, 1, 8, 1);
        // align_corners=false: dst 2 -> src 0.75, dst 3 -> 1.25.
        assert!((out[2] - 0.75).abs() < 1e-6 && (out[3] - 1.25).abs() < 1e-6);
    }
}
