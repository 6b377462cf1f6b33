//! The loop blend by scale: fine detail crosses from one direction to the other in a short part
//! of the loop, coarse structure over all of it.
//!
//! At frame `t` of `n` the forward and backward directions show the same water `n |M|` pixels
//! apart (`|D_f - D_b|`, the distance between a source pixel's two places). Blending them with
//! one weight `a = 1 - t / n` shows every structure twice wherever it is finer than that
//! distance: a reflection or a crest appears at both places, fading from one to the other over
//! the whole loop, plainly doubled in its middle half. Structure coarser than the distance
//! (blurred at that scale, the two places overlap) blends without a double image.
//!
//! So the difference of the two directions, `D = F - B`, is split into the bands of a Laplacian
//! pyramid (each level the last one blurred by `[1 2 1] / 4` and halved, each band a level minus
//! its coarser one brought back up bilinearly, so the bands sum back to `D` exactly), and each
//! band `k` of scale `sigma_k = 0.8 * 2^k` pixels crosses with its own weight
//! ([`band_weight`]) over `omega_k = clamp(sigma_k / (FADE_SCALE d), FINE_FADE, 1)` of the loop,
//! `d` the pixel's distance between the two places: the frame is `B + sum_k a_k band_k(D)`. A
//! band as coarse as `FADE_SCALE d` keeps the linear blend (`a_k = a`); the finest detail
//! crosses within `FINE_FADE` of the loop. The bands are the luminance's (the colour's detail
//! keeps the linear blend) and each band is weighed at its own level's resolution.
//!
//! **When** it crosses is staggered: around `1/2 + phase (1 - omega_k) / 2`, `phase` in [-1, 1]
//! a smooth noise of the photo's pixels ([`phase_noise`]) splatted with them, so the crossing
//! travels with the water. With one crossing time for all (`phase = 0`) the middle frame
//! would still show every fine detail twice at half weight; staggered, at any time only the
//! water whose phase is near the moment is crossing. Because the noise is smooth on the scale
//! of the distance between the two places, a source's two copies carry nearly the same phase,
//! so one fades out as the other fades in. Every `a_k` is 1 at `t = 0` and 0 at `t = n`: frames
//! 0 and n are untouched and the loop stays exact (this is a choice of when, not of what, is
//! shown).
//!
//! (Multiresolution blending in the manner of Burt and Adelson's spline, *A Multiresolution
//! Spline with Application to Image Mosaics*, 1983, with the transition taken over time instead
//! of space.)

use sim::Mask;

use super::Area;
use super::contrast::luminance;

/// The part of the loop over which the finest detail crosses from the forward to the backward
/// direction (the coarsest keeps the whole loop).
pub const FINE_FADE: f32 = 0.3;

/// A band whose scale (the standard deviation of its Gaussian, pixels) reaches this fraction
/// of the distance between the two directions' places keeps the linear blend.
pub const FADE_SCALE: f32 = 0.5;

/// The scale of the pyramid's finest band, pixels (the standard deviation of a Gaussian of about
/// its pass band); band `k` is at `2^k` times this.
const FINEST_SCALE: f32 = 0.8;

/// The pyramid's most levels (band scales up to `0.8 * 2^9 ~ 410` px).
const MAX_LEVELS: usize = 10;

/// Cells of the crossing phase's noise along the image's longer side.
pub const PHASE_CELLS: usize = 6;

/// The smallest cell of the crossing phase's noise, pixels: regions much smaller than the
/// distance between a source's two places would give its two copies unrelated phases.
pub const MIN_PHASE_CELL: f32 = 64.0;

/// The forward weight of a band of crossing width `omega` (a fraction of the loop) when the
/// linear blend's is `a` and the pixel's crossing phase is `phase` (in [-1, 1]): the band
/// crosses within `omega` of the loop around `1/2 + phase (1 - omega) / 2` (so within the loop:
/// 1 at `a = 1`, 0 at `a = 0`, and `a` itself at `omega = 1`).
pub fn band_weight(a: f32, omega: f32, phase: f32) -> f32 {
    if a <= 0.0 || a >= 1.0 {
        return a.clamp(0.0, 1.0);
    }
    let centre = 0.5 + 0.5 * phase.clamp(-1.0, 1.0) * (1.0 - omega);
    let backward = (0.5 + ((1.0 - a) - centre) / omega).clamp(0.0, 1.0);
    1.0 - backward
}

/// What a pixel's bands cross by, each `[H, W]`.
#[derive(Clone, Copy, Debug)]
pub struct Blend<'a> {
    /// The forward direction's share of the linear blend.
    pub share: &'a [f32],
    /// The distance between the two directions' places, pixels.
    pub offset: &'a [f32],
    /// The crossing phase, in [-1, 1].
    pub phase: &'a [f32],
}

/// A smooth noise over the image in [-1, 1], uniformly distributed over the pixels of `water`:
/// value noise on a lattice of [`PHASE_CELLS`] cells along the longer side, at least
/// [`MIN_PHASE_CELL`] px each (a fixed hash of the lattice point, smoothstep interpolation),
/// mapped through its ranks among the water's pixels, so that every crossing time is equally
/// common in the water (whatever part of the lattice it covers). `[H, W]`, the same for every
/// call with one mask; an empty mask ranks over the whole image.
pub fn phase_noise(water: &Mask) -> Vec<f32> {
    let (w, h) = (water.width(), water.height());
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let cell = (w.max(h) as f32 / PHASE_CELLS as f32).max(MIN_PHASE_CELL);
    let node = |i: i64, j: i64| -> f32 {
        let mut z = (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ (j as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
        z ^= z >> 31;
        z = z.wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z ^= z >> 29;
        (z >> 40) as f32 / (1u64 << 24) as f32
    };
    let smooth = |t: f32| t * t * (3.0 - 2.0 * t);
    let raw: Vec<f32> = (0..w * h)
        .map(|k| {
            let (x, y) = ((k % w) as f32 / cell, (k / w) as f32 / cell);
            let (i, j) = (x.floor() as i64, y.floor() as i64);
            let (fx, fy) = (smooth(x - i as f32), smooth(y - j as f32));
            let top = node(i, j) + fx * (node(i + 1, j) - node(i, j));
            let bottom = node(i, j + 1) + fx * (node(i + 1, j + 1) - node(i, j + 1));
            top + fy * (bottom - top)
        })
        .collect();
    // The water's values, sorted; each pixel at its value's rank among them.
    let mut sorted: Vec<f32> = raw
        .iter()
        .zip(water.as_slice())
        .filter(|(_, m)| **m)
        .map(|(v, _)| *v)
        .collect();
    if sorted.is_empty() {
        sorted = raw.clone();
    }
    sorted.sort_by(f32::total_cmp);
    let last = (sorted.len() - 1).max(1) as f32;
    raw.iter()
        .map(|v| {
            let rank = sorted.partition_point(|s| s < v).min(sorted.len() - 1);
            2.0 * rank as f32 / last - 1.0
        })
        .collect()
}

/// Turns the linear blend `linear = B + a diff` (planar `[3, H, W]`; `diff = F - B`; `a` the
/// forward direction's share, `blend.share`) into the blend by scale inside `area`: adds
/// `sum_k (a_k - a) band_k(L(diff))` to each channel, `L` the luminance (so the luminance is
/// `L(B) + sum_k a_k band_k(L(diff))` exactly; the colour's detail keeps the linear blend, as
/// the contrast step adds the luminance's detail to the three channels alike: a third of the
/// work and no colour fringes). Outside `area` nothing is written.
pub fn blend_by_scale(linear: &mut [f32], diff: &[f32], blend: &Blend, area: Area, w: usize) {
    let Area { x0, y0, x1, y1 } = area;
    let (cw, ch) = (x1 - x0, y1 - y0);
    if cw == 0 || ch == 0 {
        return;
    }
    let plane = linear.len() / 3;
    let crop = |src: &[f32]| area.crop(src, w);
    let (offset, a, phase) = (crop(blend.offset), crop(blend.share), crop(blend.phase));
    // The pyramid of the luminance difference: levels (coarsest last) and their sizes.
    let mut levels = vec![(crop(&luminance(diff, plane)), cw, ch)];
    while levels.len() < MAX_LEVELS {
        let (x, lw, lh) = levels.last().expect("one level");
        if *lw < 2 && *lh < 2 {
            break;
        }
        let next = down(x, *lw, *lh);
        levels.push(next);
    }
    // Each band's weight less `a`, at its level's pixels (sampled at the pixel's corner in the
    // full-resolution area); the bands from the first that keeps the linear blend everywhere on
    // do not change it, nor do the coarser ones.
    let weights: Vec<Vec<f32>> = levels
        .iter()
        .enumerate()
        .map(|(k, &(_, lw, lh))| {
            let (sigma, step) = (FINEST_SCALE * (1u64 << k) as f32, 1usize << k);
            (0..lw * lh)
                .map(|i| {
                    let (x, y) = (((i % lw) * step).min(cw - 1), ((i / lw) * step).min(ch - 1));
                    let j = y * cw + x;
                    let omega = (sigma / (FADE_SCALE * offset[j].max(1e-3))).clamp(FINE_FADE, 1.0);
                    band_weight(a[j], omega, phase[j]) - a[j]
                })
                .collect()
        })
        .collect();
    let used = weights
        .iter()
        .position(|wk| wk.iter().all(|&v| v == 0.0))
        .unwrap_or(levels.len());
    if used == 0 {
        return;
    }
    // Collapse: the coarsest used level whole (the residual, if every level is used) or as the
    // band to its coarser one, then each finer band added to the coarser sum brought up.
    let (top, tw, th) = &levels[used - 1];
    let mut sum: Vec<f32> = if used == levels.len() {
        top.iter()
            .zip(&weights[used - 1])
            .map(|(x, wk)| wk * x)
            .collect()
    } else {
        let (next, nw, nh) = &levels[used];
        let up_next = up(next, *nw, *nh, *tw, *th);
        top.iter()
            .zip(&up_next)
            .zip(&weights[used - 1])
            .map(|((x, u), wk)| wk * (x - u))
            .collect()
    };
    for k in (0..used - 1).rev() {
        let (x, lw, lh) = &levels[k];
        let (_, cw1, ch1) = &levels[k + 1];
        let up_coarse = up(&levels[k + 1].0, *cw1, *ch1, *lw, *lh);
        let up_sum = up(&sum, *cw1, *ch1, *lw, *lh);
        sum = x
            .iter()
            .zip(&up_coarse)
            .zip(&up_sum)
            .zip(&weights[k])
            .map(|(((x, u), s), wk)| s + wk * (x - u))
            .collect();
    }
    for c in 0..3 {
        for y in y0..y1 {
            let row = &mut linear[c * plane + y * w + x0..c * plane + y * w + x1];
            for (b, s) in row.iter_mut().zip(&sum[(y - y0) * cw..(y - y0 + 1) * cw]) {
                *b += s;
            }
        }
    }
}

/// One pyramid step down: `[1 2 1] / 4` along both axes (clamped at the border) sampled at the
/// even pixels, `[h, w] -> [ceil(h / 2), ceil(w / 2)]`.
fn down(x: &[f32], w: usize, h: usize) -> (Vec<f32>, usize, usize) {
    let (w2, h2) = (w.div_ceil(2), h.div_ceil(2));
    let tap = |i: usize, n: usize| [i.saturating_sub(1), i, (i + 1).min(n - 1)];
    const B: [f32; 3] = [0.25, 0.5, 0.25];
    // Along the rows, then down the columns.
    let rows: Vec<f32> = (0..h * w2)
        .map(|k| {
            let (y, i) = (k / w2, k % w2);
            let t = tap(2 * i, w);
            (0..3).map(|q| B[q] * x[y * w + t[q]]).sum()
        })
        .collect();
    let out = (0..h2 * w2)
        .map(|k| {
            let (j, i) = (k / w2, k % w2);
            let t = tap(2 * j, h);
            (0..3).map(|q| B[q] * rows[t[q] * w2 + i]).sum()
        })
        .collect();
    (out, w2, h2)
}

/// One pyramid step up to `[h, w]`: bilinear, level pixel `i` at full pixel `2 i` (the even
/// pixels as [`down`] samples them; an odd pixel the mean of its two neighbours, the last one
/// clamped).
fn up(x: &[f32], w2: usize, h2: usize, w: usize, h: usize) -> Vec<f32> {
    let pair = |i: usize, n2: usize| -> (usize, usize, f32) {
        let a = (i / 2).min(n2 - 1);
        if i.is_multiple_of(2) {
            (a, a, 0.0)
        } else {
            (a, (a + 1).min(n2 - 1), 0.5)
        }
    };
    let cols: Vec<(usize, usize, f32)> = (0..w).map(|i| pair(i, w2)).collect();
    (0..h * w)
        .map(|k| {
            let (y, x0) = (k / w, k % w);
            let (r0, r1, fy) = pair(y, h2);
            let (c0, c1, fx) = cols[x0];
            let top = x[r0 * w2 + c0] + fx * (x[r0 * w2 + c1] - x[r0 * w2 + c0]);
            let bottom = x[r1 * w2 + c0] + fx * (x[r1 * w2 + c1] - x[r1 * w2 + c0]);
            top + fy * (bottom - top)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pattern(n: usize, seed: usize) -> Vec<f32> {
        (0..n)
            .map(|i| ((i * 7919 + seed * 104_729) % 1009) as f32 / 1009.0)
            .collect()
    }

    #[test]
    fn the_linear_weight_everywhere_gives_the_linear_blend() {
        // Far apart places (no band reaches them) still cross linearly at t = 0, n / 2, n; and
        // places closer than every band's scale cross linearly at every t.
        let (w, h) = (23, 17);
        let plane = w * h;
        let (f, b) = (pattern(3 * plane, 1), pattern(3 * plane, 2));
        let diff: Vec<f32> = f.iter().zip(&b).map(|(f, b)| f - b).collect();
        let area = Area {
            x0: 2,
            y0: 1,
            x1: 20,
            y1: 15,
        };
        for (d, a) in [(1e3, 0.0), (1e3, 0.5), (1e3, 1.0), (0.5, 0.3), (0.5, 0.8)] {
            let linear: Vec<f32> = f
                .iter()
                .zip(&b)
                .map(|(f, b)| a * f + (1.0 - a) * b)
                .collect();
            let mut out = linear.clone();
            let (offset, share, phase) = (vec![d; plane], vec![a; plane], vec![0.0; plane]);
            let blend = Blend {
                share: &share,
                offset: &offset,
                phase: &phase,
            };
            blend_by_scale(&mut out, &diff, &blend, area, w);
            for i in 0..3 * plane {
                assert!((out[i] - linear[i]).abs() < 1e-5, "d {d} a {a} at {i}");
            }
        }
    }

    #[test]
    fn fine_detail_crosses_faster_than_coarse_structure() {
        assert_eq!(band_weight(0.9, FINE_FADE, 0.0), 1.0);
        assert_eq!(band_weight(0.1, FINE_FADE, 0.0), 0.0);
        assert!((band_weight(0.55, FINE_FADE, 0.0) - (0.5 + 0.05 / FINE_FADE)).abs() < 1e-6);
        assert!((band_weight(0.7, 1.0, 0.8) - 0.7).abs() < 1e-6);
        // A one-pixel checkerboard difference, places 40 px apart, a = 0.8: the detail comes
        // from the forward direction alone.
        let (w, h) = (32, 32);
        let plane = w * h;
        let diff: Vec<f32> = (0..3 * plane)
            .map(|i| {
                if (i % w + (i % plane) / w) % 2 == 0 {
                    0.5
                } else {
                    -0.5
                }
            })
            .collect();
        let mut out: Vec<f32> = diff.iter().map(|d| 0.8 * d).collect();
        let area = Area {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        };
        let (offset, share, phase) = (vec![40.0; plane], vec![0.8; plane], vec![0.0; plane]);
        let blend = Blend {
            share: &share,
            offset: &offset,
            phase: &phase,
        };
        blend_by_scale(&mut out, &diff, &blend, area, w);
        let at = |x: usize, y: usize| out[y * w + x];
        // Away from the border, the checkerboard at (nearly) full amplitude, not at 0.8 of it.
        assert!((at(16, 16) - 0.5).abs() < 0.02, "{}", at(16, 16));
        assert!((at(17, 16) + 0.5).abs() < 0.02, "{}", at(17, 16));
    }

    #[test]
    fn every_band_starts_and_ends_the_loop_whatever_its_phase() {
        for phase in [-1.0, -0.6, 0.0, 0.3, 1.0] {
            for omega in [FINE_FADE, 0.5, 0.8, 1.0] {
                assert_eq!(band_weight(1.0, omega, phase), 1.0, "{phase} {omega}");
                assert_eq!(band_weight(0.0, omega, phase), 0.0, "{phase} {omega}");
                // The forward weight falls as the loop goes on.
                let mut last = 1.0;
                for k in 0..=20 {
                    let w = band_weight(1.0 - k as f32 / 20.0, omega, phase);
                    assert!(w <= last + 1e-6, "{phase} {omega} at {k}");
                    last = w;
                }
            }
        }
        // The phase moves the crossing: early water has crossed at a = 0.6, late water not.
        assert_eq!(band_weight(0.6, FINE_FADE, -1.0), 0.0);
        assert_eq!(band_weight(0.4, FINE_FADE, 1.0), 1.0);
    }

    #[test]
    fn the_phase_noise_is_uniform_in_the_water_smooth_and_fixed() {
        let (w, h) = (400, 300);
        // Water in the lower part of the image only.
        let water = Mask::from_fn(w, h, |_, y| y >= 180);
        let n = phase_noise(&water);
        assert_eq!(n, phase_noise(&water));
        assert_eq!(n.len(), w * h);
        assert!(n.iter().all(|v| (-1.0..=1.0).contains(v)));
        // Uniform in the water: each quarter of [-1, 1] holds a quarter of its pixels.
        let inside: Vec<f32> = (180 * w..h * w).map(|k| n[k]).collect();
        for q in 0..4 {
            let lo = -1.0 + 0.5 * q as f32;
            let share = inside.iter().filter(|&&v| v >= lo && v < lo + 0.5).count() as f32;
            assert!(
                (share / inside.len() as f32 - 0.25).abs() < 0.01,
                "quarter {q}"
            );
        }
        // Smooth: neighbours in the water differ by a small part of the range.
        let steps: Vec<f32> = (180..h)
            .flat_map(|y| (1..w).map(move |x| (y, x)))
            .map(|(y, x)| (n[y * w + x] - n[y * w + x - 1]).abs())
            .collect();
        let max = steps.iter().copied().fold(0.0f32, f32::max);
        let mean = steps.iter().sum::<f32>() / steps.len() as f32;
        assert!(max < 0.2 && mean < 0.03, "{max} {mean}");
        assert!(phase_noise(&Mask::filled(0, 5, true)).is_empty());
        // An empty mask ranks over the whole image.
        let all = phase_noise(&Mask::filled(w, h, false));
        assert!(all.iter().any(|&v| v < -0.9) && all.iter().any(|&v| v > 0.9));
    }
}
