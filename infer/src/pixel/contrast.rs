//! The contrast the loop blend keeps: local statistics of the photo carried with its pixels, and
//! the gain that gives a blended frame the texture contrast its source pixels had.
//!
//! Blending the forward and backward splats averages two different parts of the water at one
//! pixel: at the middle of the loop the texture's local standard deviation falls to about
//! `sqrt(a^2 + (1 - a)^2) ~ 0.71` of the photo's where the two are uncorrelated, and bilinear
//! splatting at fractional displacements blurs it further. The frame looks washed out and
//! doubled next to the photo at frames 0 and n. Variance-preserving blending (as in
//! Heitz and Neyret, *High-Performance By-Example Noise using a Histogram-Preserving Blending
//! Operator*, HPG 2018) restores it: the frame's high-pass part is scaled by the ratio of the
//! contrast its sources had (the photo's local standard deviation, splatted and blended with the
//! same weights as the colours) to the contrast the blend has. Where the two directions agree
//! (slow water, one direction only) the ratio is 1 and nothing changes.

use rayon::prelude::*;

/// Radius of the box window of the local statistics, pixels (a `5 x 5` window).
pub const WINDOW_RADIUS: usize = 2;

/// The largest gain on a frame's high-pass part: two uncorrelated halves need `sqrt(2)`, the
/// splat's own blur a little more; beyond this, a near-flat blend would have its noise blown up.
pub const MAX_GAIN: f32 = 2.0;

/// Luminance of a planar `[3, H, W]` image (Rec. 601 weights), `[H, W]`.
pub fn luminance(rgb: &[f32], plane: usize) -> Vec<f32> {
    (0..plane)
        .map(|j| 0.299 * rgb[j] + 0.587 * rgb[plane + j] + 0.114 * rgb[2 * plane + j])
        .collect()
}

/// Mean of `x` (`[H, W]`) over the `(2 r + 1)^2` box around each pixel, the window clipped at the
/// image's border: prefix sums along the rows, then a running sum of rows down the columns (both
/// in f64, so the running sum does not drift). Rows, then strips of columns, in parallel.
pub fn box_mean(x: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    if w == 0 || h == 0 {
        return Vec::new();
    }
    // Along the rows: the sum over [x - r, x + r] clipped.
    let mut rows = vec![0.0f64; w * h];
    rows.par_chunks_mut(w).zip(x.par_chunks(w)).for_each_init(
        || vec![0.0f64; w + 1],
        |prefix, (dst, src)| {
            for (i, v) in src.iter().enumerate() {
                prefix[i + 1] = prefix[i] + *v as f64;
            }
            for (i, d) in dst.iter_mut().enumerate() {
                *d = prefix[(i + r + 1).min(w)] - prefix[i.saturating_sub(r)];
            }
        },
    );
    // Down the columns, a strip of `STRIP` columns per task: the window's rows [y - r, y + r]
    // clipped, kept as a running sum.
    const STRIP: usize = 64;
    let strips: Vec<Vec<f32>> = (0..w.div_ceil(STRIP))
        .into_par_iter()
        .map(|s| {
            let (c0, c1) = (s * STRIP, ((s + 1) * STRIP).min(w));
            let sw = c1 - c0;
            let cols: Vec<f64> = (c0..c1)
                .map(|i| ((i + r + 1).min(w) - i.saturating_sub(r)) as f64)
                .collect();
            let row = |y: usize| &rows[y * w + c0..y * w + c1];
            let mut out = vec![0.0f32; sw * h];
            let mut acc = vec![0.0f64; sw];
            for y in 0..=r.min(h - 1) {
                acc.iter_mut().zip(row(y)).for_each(|(a, v)| *a += v);
            }
            for y in 0..h {
                let count = ((y + r + 1).min(h) - y.saturating_sub(r)) as f64;
                for ((o, a), c) in out[y * sw..(y + 1) * sw].iter_mut().zip(&acc).zip(&cols) {
                    *o = (a / (count * c)) as f32;
                }
                if y + r + 1 < h {
                    acc.iter_mut()
                        .zip(row(y + r + 1))
                        .for_each(|(a, v)| *a += v);
                }
                if y >= r {
                    acc.iter_mut().zip(row(y - r)).for_each(|(a, v)| *a -= v);
                }
            }
            out
        })
        .collect();
    let mut out = vec![0.0f32; w * h];
    for (s, strip) in strips.iter().enumerate() {
        let (c0, sw) = (s * STRIP, strip.len() / h);
        for y in 0..h {
            out[y * w + c0..y * w + c0 + sw].copy_from_slice(&strip[y * sw..(y + 1) * sw]);
        }
    }
    out
}

/// Local standard deviation of `x` (`[H, W]`) over the `(2 r + 1)^2` box (clipped at the
/// border), `[H, W]`.
pub fn local_std(x: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    local_mean_and_std(x, w, h, r).1
}

/// The local mean and standard deviation of `x` (`[H, W]`) over the `(2 r + 1)^2` box.
pub fn local_mean_and_std(x: &[f32], w: usize, h: usize, r: usize) -> (Vec<f32>, Vec<f32>) {
    let sq: Vec<f32> = x.iter().map(|v| v * v).collect();
    let (m, m2) = (box_mean(x, w, h, r), box_mean(&sq, w, h, r));
    let s = m
        .iter()
        .zip(&m2)
        .map(|(m, m2)| (m2 - m * m).max(0.0).sqrt())
        .collect();
    (m, s)
}

/// The gain on the high-pass part of a pixel whose sources had contrast `target` and whose
/// blend has `actual`: in `[1, MAX_GAIN]`, 1 where the blend is flat (nothing to restore).
pub fn gain(target: f32, actual: f32) -> f32 {
    if actual <= 1e-4 || target <= actual {
        return 1.0;
    }
    (target / actual).min(MAX_GAIN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_mean_is_the_clipped_window_mean() {
        let (w, h) = (7, 5);
        let x: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 11) as f32).collect();
        for r in [0, 1, 2, 6] {
            let m = box_mean(&x, w, h, r);
            for y in 0..h {
                for xx in 0..w {
                    let (mut s, mut c) = (0.0, 0);
                    for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
                        for xi in xx.saturating_sub(r)..=(xx + r).min(w - 1) {
                            s += x[yy * w + xi];
                            c += 1;
                        }
                    }
                    assert!(
                        (m[y * w + xx] - s / c as f32).abs() < 1e-5,
                        "r {r} at {xx},{y}"
                    );
                }
            }
        }
    }

    #[test]
    fn local_std_of_a_flat_image_is_zero_and_the_gain_is_one() {
        let (w, h) = (6, 4);
        let s = local_std(&vec![0.3; w * h], w, h, 2);
        assert!(s.iter().all(|v| v.abs() < 1e-6));
        assert_eq!(gain(0.2, 0.0), 1.0);
        assert_eq!(gain(0.1, 0.2), 1.0);
        assert_eq!(gain(0.2, 0.1), 2.0);
        assert_eq!(gain(1.0, 0.1), MAX_GAIN);
    }
}
