//! The weight-free cinemagraph renderer: Eulerian softmax splatting of the photo's own pixels,
//! forward and backward in time with the symmetric loop blend, holes filled from the other
//! direction and then the still, the blend taken band by band ([`scales`]), the blend's texture
//! contrast kept ([`contrast`]), and everything outside the fluid mask static.
//!
//! Frame `t` of `n`: the fluid's pixels splatted forward by `Euler(M, t)` and backward by
//! `Euler(-M, n - t)`, each direction normalised on its own, blended with `a = 1 - t / n` (fine
//! detail crossing faster, at staggered times), a hole of one direction filled from the other
//! before the still, the blend's high-pass part given back the contrast its source pixels had
//! (see [`render_pixels`]), and `frame = mask fluid + (1 - mask) I0`. Frame 0 and frame n are
//! the still exactly: the loop is seamless.

pub mod contrast;
pub mod scales;

use sim::{Mask, MotionField};

use contrast::{WINDOW_RADIUS, gain, local_mean_and_std, local_std, luminance};

/// One frame of the pixel renderer, planar `[3, H, W]` in [0, 1].
#[derive(Clone, Debug)]
pub struct PixelFrame {
    /// The composite frame.
    pub image: Vec<f32>,
    /// The moving layer (splatted pixels, holes filled from the still).
    pub fluid: Vec<f32>,
}

/// How far inside the fluid mask a pixel must be to be splatted, pixels: the mask's edge
/// pixels are partly bank or wall (a hand-painted mask cannot follow the water to the pixel),
/// and carried out into the water they drew a bright line parallel to the edge.
pub const SOURCE_MARGIN: usize = 2;

/// The pixels of `mask` whose `(2 r + 1)^2` neighbourhood lies in the mask (the image's border
/// counts as inside: water cut by the frame goes on beyond it).
pub fn interior(mask: &Mask, r: usize) -> Mask {
    let (w, h) = (mask.width(), mask.height());
    let rows = Mask::from_fn(w, h, |x, y| {
        (x.saturating_sub(r)..=(x + r).min(w - 1)).all(|xx| mask.get(xx, y))
    });
    Mask::from_fn(w, h, |x, y| {
        (y.saturating_sub(r)..=(y + r).min(h - 1)).all(|yy| rows.get(x, yy))
    })
}

/// What the pixel renderer computes once per animation from the photo and its fluid mask.
#[derive(Clone, Debug)]
pub struct PixelSources {
    /// The pixels that are splatted: `interior(mask, SOURCE_MARGIN)`.
    pub sources: Mask,
    /// The photo's local contrast, the standard deviation of its luminance over the
    /// [`WINDOW_RADIUS`] box, `[H, W]`: carried with the pixels as the blend's target contrast.
    pub contrast: Vec<f32>,
    /// Where the blend's contrast is measured: the mask's bounding box grown by the window.
    pub area: Area,
    /// Each pixel's crossing phase in [-1, 1] ([`scales::phase_noise`]): carried with the
    /// pixels, it staggers when their fine detail crosses from one direction to the other.
    pub phase: Vec<f32>,
}

impl PixelSources {
    /// The sources of `still` (planar `[3, H, W]` in [0, 1]) under the fluid `mask`.
    pub fn new(still: &[f32], mask: &Mask) -> Self {
        let (w, h) = (mask.width(), mask.height());
        PixelSources {
            sources: interior(mask, SOURCE_MARGIN),
            contrast: local_std(&luminance(still, w * h), w, h, WINDOW_RADIUS),
            area: Area::around(mask, WINDOW_RADIUS),
            phase: scales::phase_noise(mask),
        }
    }
}

/// The planes of a splat: RGB, the local contrast, the crossing phase (each times the taps'
/// weights), then the weight received.
const SPLAT_PLANES: usize = 6;

/// The splat's plane of the local contrast.
const CONTRAST: usize = 3;

/// The splat's plane of the crossing phase.
const PHASE: usize = 4;

/// The splat's plane of received weight.
const WEIGHT: usize = SPLAT_PLANES - 1;

/// Splats the fluid pixels of `still` displaced by `disp` (bilinear taps): `[rgb, contrast,
/// phase, weight]` planes, each pixel's colour, local contrast and crossing phase times its tap
/// weight, and the weight received.
fn splat(still: &[f32], src: &PixelSources, disp: &MotionField) -> Vec<f32> {
    let mask = &src.sources;
    let (w, h) = (mask.width(), mask.height());
    let plane = w * h;
    let mut acc = vec![0.0f32; SPLAT_PLANES * plane];
    let (du, dv) = (disp.u(), disp.v());
    for (i, _) in mask.as_slice().iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = ((i % w) as f32 + du[i], (i / w) as f32 + dv[i]);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let taps = [
            (0, 0, (1.0 - fx) * (1.0 - fy)),
            (1, 0, fx * (1.0 - fy)),
            (0, 1, (1.0 - fx) * fy),
            (1, 1, fx * fy),
        ];
        for (ox, oy, k) in taps {
            let (tx, ty) = (x0 as i64 + ox, y0 as i64 + oy);
            if tx < 0 || ty < 0 || tx >= w as i64 || ty >= h as i64 || k <= 0.0 {
                continue;
            }
            let j = ty as usize * w + tx as usize;
            for c in 0..3 {
                acc[c * plane + j] += k * still[c * plane + i];
            }
            acc[CONTRAST * plane + j] += k * src.contrast[i];
            acc[PHASE * plane + j] += k * src.phase[i];
            acc[WEIGHT * plane + j] += k;
        }
    }
    acc
}

/// Renders one frame from the displacements `D_f = Euler(M, t)` and `D_b = Euler(-M, n - t)`.
///
/// `still`: planar `[3, H, W]` in [0, 1]; `mask`: the fluid (only it moves); `src`: the
/// splatted pixels and the photo's local contrast, [`PixelSources::new`] (once per animation).
///
/// 1. **Directions.** Each direction is splatted and normalised on its own, `F = S_f / S_wf`,
///    `B = S_b / S_wb`, with a validity `v = min(1, S_w)` (the share of a pixel that received
///    water). A hole of one direction is filled from the other, then from the still:
///    `F' = v_f F + (1 - v_f)(r_b v_b B + (1 - r_b v_b) I0)` and `B'` alike, so the still shows
///    only where neither direction brought water. The reach `r_b = min(1, 4 t / n)`
///    (`r_f = min(1, 4 (n - t) / n)`) lets the still take the other direction's place in the
///    loop's first and last quarter, where that direction is nearly a whole loop away from the
///    frame the loop starts from or returns to (the lake's loop-closing step went 1.31 -> 1.04).
///    (Before 2026-12-18 one blend filled the forward direction's holes by the still at weight
///    `a`: upstream of the water, half of the middle frames was the unmoving photo, a light seam
///    along the upstream edge.)
/// 2. **Share.** The forward direction's share of the blend is `a` where both directions are
///    whole; at a hole's edge it is feathered, `p = a f_f / (a f_f + (1 - a) f_b)` with `f` the
///    direction's feathered validity (0 in its holes, rising to 1 over [`FEATHER_RADIUS`]
///    pixels), so that the frame passes from both directions to one over that distance instead
///    of at a line (the seam parallel to a wall that the water leaves). `Y = B' + p (F' - B')`.
/// 3. **Bands.** [`scales::blend_by_scale`] takes `F' - B'` band by band: detail finer than the
///    distance between the two directions' places crosses within part of the loop at a time
///    that travels with the water (the pixels' [`PixelSources::phase`], splatted with them), so
///    that no frame shows all of it twice; coarse structure keeps the share `p`.
/// 4. **Contrast.** The target contrast `s_T` blends the photo's local contrast (splatted and
///    filled like the colours) with the share `p`; the blend's own is `s_Y`, the local standard
///    deviation of `Y`'s luminance. Inside the mask, `fluid = Y + (g - 1)(L - box(L))` (`L` the
///    luminance of `Y`), `g = clamp(s_T / s_Y, 1, MAX_GAIN)`, clamped to [0, 1]: the blend's
///    high-pass part gets back the contrast that averaging two different parts of the water and
///    the bilinear splat took from it. (The luminance's high-pass part is added to the three
///    channels alike: two box filters a frame instead of five, and no colour fringes.)
///
/// Frames 0 and n (one direction, no blend) are `v F + (1 - v) I0` of that direction.
pub fn render_pixels(
    still: &[f32],
    mask: &Mask,
    src: &PixelSources,
    disp_fwd: &MotionField,
    disp_bwd: &MotionField,
    t: usize,
    n: usize,
) -> PixelFrame {
    let (w, h) = (mask.width(), mask.height());
    let plane = w * h;
    let a = if n == 0 {
        1.0
    } else {
        1.0 - t as f32 / n as f32
    };
    // A direction of weight 0 is not splatted: frame 0 and frame n are one exact splat.
    let fwd = (a > 0.0).then(|| splat(still, src, disp_fwd));
    let bwd = (a < 1.0).then(|| splat(still, src, disp_bwd));
    let both = fwd.is_some() && bwd.is_some();
    let validity = |acc: &Option<Vec<f32>>| match acc {
        Some(acc) => acc[WEIGHT * plane..]
            .iter()
            .map(|&s| if s <= 1e-6 { 0.0 } else { s.min(1.0) })
            .collect(),
        None => vec![0.0; plane],
    };
    let (valid_f, valid_b) = (validity(&fwd), validity(&bwd));
    // How far each direction fills the other's holes: fully but in the loop's last quarter
    // (first quarter), where the forward (backward) splat is far from the frame the loop returns
    // to and the still takes its place.
    let (reach_f, reach_b) = ((4.0 * a).min(1.0), (4.0 * (1.0 - a)).min(1.0));
    // The forward direction's share of the blend, feathered at the holes' edges, over the
    // mask's area (beyond it, where the frame is the still, `a`).
    let share: Vec<f32> = if both {
        let area = src.area;
        let (ff, fb) = (feather(&valid_f, w, area), feather(&valid_b, w, area));
        let mut share = vec![a; plane];
        let cw = area.x1 - area.x0;
        for (k, (&ff, &fb)) in ff.iter().zip(&fb).enumerate() {
            // A hole that the other direction does not fill is not feathered away.
            let (ff, fb) = (1.0 - reach_b * (1.0 - ff), 1.0 - reach_f * (1.0 - fb));
            let (pf, pb) = (a * ff, (1.0 - a) * fb);
            let (x, y) = (area.x0 + k % cw, area.y0 + k / cw);
            share[y * w + x] = if pf + pb > 1e-6 { pf / (pf + pb) } else { a };
        }
        share
    } else {
        Vec::new()
    };
    let mut fluid = vec![0.0; 3 * plane];
    let mut diff = if both {
        vec![0.0; 3 * plane]
    } else {
        Vec::new()
    };
    let mut target = vec![0.0; plane];
    let mut phase = if both { vec![0.0; plane] } else { Vec::new() };
    for j in 0..plane {
        // The normalised colour, contrast and phase of one direction.
        let side = |acc: &Option<Vec<f32>>| -> [f32; WEIGHT] {
            match acc {
                Some(acc) if acc[WEIGHT * plane + j] > 1e-6 => {
                    std::array::from_fn(|c| acc[c * plane + j] / acc[WEIGHT * plane + j])
                }
                _ => [0.0; WEIGHT],
            }
        };
        let (f, b) = (side(&fwd), side(&bwd));
        let (vf, vb) = (valid_f[j], valid_b[j]);
        // Each direction with its holes filled from the other, then the still.
        let filled = |c: usize, still: f32| {
            let (rf, rb) = (reach_f * vf, reach_b * vb);
            let f_filled = vf * f[c] + (1.0 - vf) * (rb * b[c] + (1.0 - rb) * still);
            let b_filled = vb * b[c] + (1.0 - vb) * (rf * f[c] + (1.0 - rf) * still);
            (f_filled, b_filled)
        };
        if both {
            let p = share[j];
            for c in 0..3 {
                let (ff, bf) = filled(c, still[c * plane + j]);
                fluid[c * plane + j] = bf + p * (ff - bf);
                diff[c * plane + j] = ff - bf;
            }
            let (ff, bf) = filled(CONTRAST, src.contrast[j]);
            target[j] = bf + p * (ff - bf);
            let (ff, bf) = filled(PHASE, src.phase[j]);
            phase[j] = bf + p * (ff - bf);
        } else {
            // One direction (frame 0 or n): its water where it has some, the still elsewhere.
            let (v, x) = if vf > 0.0 { (vf, f) } else { (vb, b) };
            for c in 0..3 {
                fluid[c * plane + j] = v * x[c] + (1.0 - v) * still[c * plane + j];
            }
            target[j] = v * x[CONTRAST] + (1.0 - v) * src.contrast[j];
        }
    }
    if both && src.area.x1 > src.area.x0 {
        // The distance between a source pixel's two places, `|D_f - D_b|` (about `n |M|`).
        let offset: Vec<f32> = (0..plane)
            .map(|j| {
                let du = disp_fwd.u()[j] - disp_bwd.u()[j];
                let dv = disp_fwd.v()[j] - disp_bwd.v()[j];
                du.hypot(dv)
            })
            .collect();
        let blend = scales::Blend {
            share: &share,
            offset: &offset,
            phase: &phase,
        };
        scales::blend_by_scale(&mut fluid, &diff, &blend, src.area, w);
        keep_contrast(&mut fluid, &target, mask, src.area);
    }
    let mut image = still.to_vec();
    for (j, _) in mask.as_slice().iter().enumerate().filter(|(_, m)| **m) {
        for c in 0..3 {
            image[c * plane + j] = fluid[c * plane + j];
        }
    }
    PixelFrame { image, fluid }
}

/// How far into a direction's water its share of the blend ramps up from a hole's edge, pixels.
pub const FEATHER_RADIUS: usize = 24;

/// The feathering of a direction's validity `v` (`[H, W]`, `W = w`) at its holes' edges, over
/// `area` (`[area height, area width]`, the box clipped at the area's border):
/// `smoothstep(clamp(2 box(v) - 1, 0, 1))` with a box of radius [`FEATHER_RADIUS`]: 0 in a
/// hole, rising from 0 at a straight hole edge to 1 `FEATHER_RADIUS` pixels inside, 1 far
/// from holes.
fn feather(v: &[f32], w: usize, area: Area) -> Vec<f32> {
    contrast::box_mean(
        &area.crop(v, w),
        area.x1 - area.x0,
        area.y1 - area.y0,
        FEATHER_RADIUS,
    )
    .into_iter()
    .map(|m| {
        let x = (2.0 * m - 1.0).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    })
    .collect()
}

/// Step 2 of [`render_pixels`]: adds to `fluid` (planar `[3, H, W]`) inside `mask` the
/// high-pass part of its luminance times `g - 1`, so that its local contrast approaches `target`
/// (`[H, W]`). The statistics are taken over `area`, the mask's bounding box grown by the window.
fn keep_contrast(fluid: &mut [f32], target: &[f32], mask: &Mask, area: Area) {
    let (w, plane) = (mask.width(), mask.width() * mask.height());
    let Area { x0, y0, x1, y1 } = area;
    let (cw, ch) = (x1 - x0, y1 - y0);
    let lum: Vec<f32> = (y0..y1)
        .flat_map(|y| (x0..x1).map(move |x| y * w + x))
        .map(|j| 0.299 * fluid[j] + 0.587 * fluid[plane + j] + 0.114 * fluid[2 * plane + j])
        .collect();
    let (mean, actual) = local_mean_and_std(&lum, cw, ch, WINDOW_RADIUS);
    for y in y0..y1 {
        for x in x0..x1 {
            let j = y * w + x;
            if !mask.get(x, y) {
                continue;
            }
            let k = (y - y0) * cw + (x - x0);
            let g = gain(target[j], actual[k]);
            if g == 1.0 {
                continue;
            }
            let detail = (g - 1.0) * (lum[k] - mean[k]);
            for c in 0..3 {
                let v = &mut fluid[c * plane + j];
                *v = (*v + detail).clamp(0.0, 1.0);
            }
        }
    }
}

/// A pixel rectangle `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Area {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// One past the last column.
    pub x1: usize,
    /// One past the last row.
    pub y1: usize,
}

impl Area {
    /// The values of an `[H, W]` plane (`W = w`) inside the area, row-major
    /// `[y1 - y0, x1 - x0]`.
    pub fn crop(&self, plane: &[f32], w: usize) -> Vec<f32> {
        (self.y0..self.y1)
            .flat_map(|y| plane[y * w + self.x0..y * w + self.x1].iter().copied())
            .collect()
    }

    /// The bounding box of `mask`'s pixels grown by `r` (clipped to the image); empty (`x0 = x1`)
    /// for an empty mask.
    pub fn around(mask: &Mask, r: usize) -> Area {
        let (w, h) = (mask.width(), mask.height());
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for (i, _) in mask.as_slice().iter().enumerate().filter(|(_, m)| **m) {
            let (x, y) = (i % w, i / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
        if x0 >= x1 {
            return Area {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            };
        }
        Area {
            x0: x0.saturating_sub(r),
            y0: y0.saturating_sub(r),
            x1: (x1 + r).min(w),
            y1: (y1 + r).min(h),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stripes(w: usize, h: usize) -> Vec<f32> {
        (0..3)
            .flat_map(|_| {
                (0..h).flat_map(move |_| (0..w).map(|x| if (x / 3) % 2 == 0 { 0.9 } else { 0.1 }))
            })
            .collect()
    }

    #[test]
    fn uniform_motion_translates_inside_the_mask_and_keeps_the_outside() {
        let (w, h) = (40, 20);
        let still = stripes(w, h);
        let mask = Mask::from_fn(w, h, |_, y| y >= 10);
        let m = MotionField::from_fn(w, h, |_, _| [1.0, 0.0]);
        let neg = MotionField::from_fn(w, h, |_, _| [-1.0, 0.0]);
        // The stripes' period is 6: after 2 steps forward and 10 backward the two directions
        // show the same stripes, so the blend is the translation and its contrast is kept.
        let n = 12;
        let f = render_pixels(
            &still,
            &mask,
            &PixelSources::new(&still, &mask),
            &sim::euler_displacement(&m, 2),
            &sim::euler_displacement(&neg, n - 2),
            2,
            n,
        );
        // Outside the mask: the still.
        for y in 0..10 {
            for x in 0..w {
                assert_eq!(f.image[y * w + x], still[y * w + x]);
            }
        }
        // Inside, away from the left border, the still shifted by 2 (to 1e-3: the band blend's
        // coarse bands, weighed at their own resolution, carry a few 1e-4 of the difference at
        // the hole's edge 8 px away).
        for (x, y) in [(20, 15), (21, 16), (25, 19)] {
            let expect = still[y * w + x - 2];
            assert!(
                (f.image[y * w + x] - expect).abs() < 1e-3,
                "{} vs {expect}",
                f.image[y * w + x]
            );
        }
        // Frames 0 and n are the still.
        let zero = MotionField::zeros(w, h);
        let f0 = render_pixels(
            &still,
            &mask,
            &PixelSources::new(&still, &mask),
            &zero,
            &sim::euler_displacement(&neg, n),
            0,
            n,
        );
        let fn_ = render_pixels(
            &still,
            &mask,
            &PixelSources::new(&still, &mask),
            &sim::euler_displacement(&m, n),
            &zero,
            n,
            n,
        );
        assert_eq!(f0.image, still);
        assert_eq!(fn_.image, still);
    }
    #[test]
    fn upstream_holes_are_filled_from_the_other_direction_not_the_still() {
        // Water moving right from a wall at x = 10: the forward splat leaves columns
        // 10..10 + t empty; the backward splat (moving left) brings water there.
        let (w, h, n) = (60, 8, 20);
        let still = stripes(w, h);
        let mask = Mask::from_fn(w, h, |x, _| x >= 10);
        let m = MotionField::from_fn(w, h, |_, _| [1.0, 0.0]);
        let neg = MotionField::from_fn(w, h, |_, _| [-1.0, 0.0]);
        let t = n / 2;
        let f = render_pixels(
            &still,
            &mask,
            &PixelSources::new(&still, &mask),
            &sim::euler_displacement(&m, t),
            &sim::euler_displacement(&neg, n - t),
            t,
            n,
        );
        let y = 4;
        for x in 11..10 + t {
            // All of it from the backward splat (the pixel n - t to the right), none from the
            // still (the old blend gave half the still here, 0.4 off: a light seam along the
            // wall); to 5e-3: the band blend weighs its coarse bands at their own resolution, so
            // the band next to the hole's edge carries up to ~1e-3 of the stripes beyond it.
            let want = still[y * w + x + (n - t)];
            assert!(
                (f.image[y * w + x] - want).abs() < 5e-3,
                "x = {x}: {} vs {want}",
                f.image[y * w + x]
            );
        }
    }

    /// A reproducible noise image, planar `[3, H, W]` in [0.1, 0.9].
    fn noise(w: usize, h: usize) -> Vec<f32> {
        let mut state = 0x9e37_79b9_u32;
        (0..3 * w * h)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                0.1 + 0.8 * (state as f32 / u32::MAX as f32)
            })
            .collect()
    }

    /// Mean local contrast of the luminance over the rows `y0..y1`, columns `x0..x1`.
    fn mean_contrast(
        img: &[f32],
        w: usize,
        h: usize,
        (x0, x1, y0, y1): (usize, usize, usize, usize),
    ) -> f32 {
        let s = local_std(&luminance(img, w * h), w, h, WINDOW_RADIUS);
        let (mut sum, mut c) = (0.0, 0);
        for y in y0..y1 {
            for x in x0..x1 {
                sum += s[y * w + x];
                c += 1;
            }
        }
        sum / c as f32
    }

    /// Noise (`w x h`) drifting right by `speed` px a frame, at frame `n / 2` of `n`: the photo,
    /// the renderer's frame and the plain blend `(F + B) / 2` of the two directions (a hole of
    /// either from the still), each planar `[3, H, W]`.
    fn mid_loop(w: usize, h: usize, n: usize, speed: f32) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let still = noise(w, h);
        let mask = Mask::from_fn(w, h, |_, _| true);
        let m = MotionField::from_fn(w, h, |_, _| [speed, 0.0]);
        let neg = MotionField::from_fn(w, h, |_, _| [-speed, 0.0]);
        let t = n / 2;
        let src = PixelSources::new(&still, &mask);
        let (fwd, bwd) = (
            sim::euler_displacement(&m, t),
            sim::euler_displacement(&neg, n - t),
        );
        let frame = render_pixels(&still, &mask, &src, &fwd, &bwd, t, n).image;
        let (sf, sb) = (splat(&still, &src, &fwd), splat(&still, &src, &bwd));
        let plane = w * h;
        let plain = (0..3 * plane)
            .map(|i| {
                let j = i % plane;
                let (wf, wb) = (sf[WEIGHT * plane + j], sb[WEIGHT * plane + j]);
                if wf <= 1e-6 || wb <= 1e-6 {
                    return still[i];
                }
                0.5 * sf[i] / wf + 0.5 * sb[i] / wb
            })
            .collect();
        (still, frame, plain)
    }

    #[test]
    fn the_middle_of_the_loop_keeps_the_photo_s_contrast() {
        // Water drifting right by 0.65 px a frame over noise: at t = n / 2 the two directions
        // show different noise (and the bilinear splat blurs both). The plain blend keeps about
        // half of the photo's local contrast; the renderer gives most of it back.
        let (w, h, n) = (64, 32, 20);
        let (still, f, plain) = mid_loop(w, h, n, 0.65);
        let region = (12, w - 12, 4, h - 4);
        let photo = mean_contrast(&still, w, h, region);
        let (kept, blended) = (
            mean_contrast(&f, w, h, region),
            mean_contrast(&plain, w, h, region),
        );
        assert!(
            blended < 0.65 * photo,
            "plain blend {blended} vs photo {photo}"
        );
        assert!(
            kept > 0.9 * photo && kept < 1.1 * photo,
            "kept {kept} vs photo {photo}"
        );
        assert!(f.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    /// The correlation of the luminance's high-pass part of `img` between each pixel of
    /// `(x0..x1, y0..y1)` and the one `lag` pixels to its left: the share of the water shown
    /// twice, `lag` apart.
    fn double_image(
        img: &[f32],
        w: usize,
        h: usize,
        lag: usize,
        (x0, x1, y0, y1): (usize, usize, usize, usize),
    ) -> f32 {
        let lum = luminance(img, w * h);
        let mean = contrast::box_mean(&lum, w, h, WINDOW_RADIUS);
        let hp: Vec<f32> = lum.iter().zip(&mean).map(|(l, m)| l - m).collect();
        let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
        for y in y0..y1 {
            for x in x0..x1 {
                let (p, q) = (hp[y * w + x], hp[y * w + x - lag]);
                ab += p * q;
                aa += p * p;
                bb += q * q;
            }
        }
        ab / (aa * bb).sqrt()
    }

    #[test]
    fn the_middle_of_the_loop_shows_the_water_mostly_once() {
        // Noise drifting right by 1 px a frame: at t = n / 2 the forward and backward
        // directions show each source n = 24 px apart. The plain blend shows all of it twice;
        // the renderer's fine detail crosses at staggered times.
        let (w, h, n) = (480, 96, 24);
        let (_, f, plain) = mid_loop(w, h, n, 1.0);
        let region = (2 * n + 4, w - n, 4, h - 4);
        let (ours, blended) = (
            double_image(&f, w, h, n, region),
            double_image(&plain, w, h, n, region),
        );
        assert!(blended > 0.4, "plain blend {blended}");
        assert!(
            ours < 0.6 * blended,
            "renderer {ours} vs plain blend {blended}"
        );
    }

    #[test]
    fn a_hole_at_the_loop_s_end_is_filled_from_the_still() {
        // Water moving right across the whole image: at t = n - 1 the backward direction (one
        // frame from the still) has left the last column, which the forward direction fills with
        // water from n - 1 px upstream. Frame n is the still, so the still takes most of it.
        let (w, h, n) = (60, 8, 22);
        let still = stripes(w, h);
        let mask = Mask::from_fn(w, h, |_, _| true);
        let m = MotionField::from_fn(w, h, |_, _| [1.0, 0.0]);
        let neg = MotionField::from_fn(w, h, |_, _| [-1.0, 0.0]);
        let t = n - 1;
        let f = render_pixels(
            &still,
            &mask,
            &PixelSources::new(&still, &mask),
            &sim::euler_displacement(&m, t),
            &sim::euler_displacement(&neg, n - t),
            t,
            n,
        );
        let (y, x) = (4, w - 1);
        let (photo, upstream) = (still[y * w + x], still[y * w + x - t]);
        assert!((photo - upstream).abs() > 0.5, "the two must differ here");
        let still_weight = (f.image[y * w + x] - upstream) / (photo - upstream);
        assert!(still_weight > 0.6, "{still_weight}");
    }

    #[test]
    fn the_share_ramps_over_the_feather_radius_at_a_hole_edge() {
        let (w, h) = (80, 3);
        let v: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 30 { 0.0 } else { 1.0 })
            .collect();
        let area = Area {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        };
        let f = feather(&v, w, area);
        let at = |x: usize| f[w + x];
        assert_eq!(at(10), 0.0);
        assert!(at(30) < 0.05, "{}", at(30));
        assert!(at(30 + FEATHER_RADIUS / 2) > 0.3 && at(30 + FEATHER_RADIUS / 2) < 0.7);
        assert_eq!(at(30 + FEATHER_RADIUS + 1), 1.0);
        assert!((31..50).all(|x| at(x) >= at(x - 1)));
    }
}
