//! The weight-free cinemagraph renderer: Eulerian softmax splatting of the photo's own pixels,
//! forward and backward in time with the symmetric loop blend, holes filled from the still, and
//! everything outside the fluid mask static.
//!
//! Frame `t` of `n`: the fluid's pixels splatted forward by `Euler(M, t)` and backward by
//! `Euler(-M, n - t)`, each direction normalised on its own, blended with `a = 1 - t / n`, a
//! hole of one direction filled from the other before the still (see [`render_pixels`]), and
//! `frame = mask fluid + (1 - mask) I0`. Frame 0 and frame n are the still exactly: the loop is
//! seamless.

use sim::{Mask, MotionField};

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

/// Splats the fluid pixels of `still` displaced by `disp` (bilinear taps): `[rgb, weight]`
/// planes, each pixel's colour times its tap weight, and the weight received.
fn splat(still: &[f32], mask: &Mask, disp: &MotionField) -> Vec<f32> {
    let (w, h) = (mask.width(), mask.height());
    let plane = w * h;
    let mut acc = vec![0.0f32; 4 * plane];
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
            acc[3 * plane + j] += k;
        }
    }
    acc
}

/// Renders one frame from the displacements `D_f = Euler(M, t)` and `D_b = Euler(-M, n - t)`.
///
/// `still`: planar `[3, H, W]` in [0, 1]; `mask`: the fluid (only it moves); `sources`: the
/// pixels that are splatted, `interior(mask, SOURCE_MARGIN)` (computed once per animation).
///
/// Each direction is splatted and normalised on its own, `F = S_f / S_wf`, `B = S_b / S_wb`,
/// with a validity `v = min(1, S_w)` (the share of a pixel that received water). The loop blend
/// `a = 1 - t / n` weighs them, and the part of one direction that is a hole is taken from the
/// other direction before the still: `fluid = w_f F + w_b B + (1 - v_f)(1 - v_b) I0` with
/// `w_f = v_f (a + (1 - a)(1 - v_b))`, `w_b = v_b ((1 - a) + a (1 - v_f))` (the weights sum to
/// 1). The still shows only where neither direction brought water. (Before, one blend
/// `(S_f a + S_b (1 - a) + h I0) / (..)` with `h = 1 - S_w` filled the forward direction's holes
/// by the still at weight `a`: upstream of the water, where the forward splat has left, half
/// of the middle frames was the unmoving photo, a light seam along the upstream edge.)
pub fn render_pixels(
    still: &[f32],
    mask: &Mask,
    sources: &Mask,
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
    let fwd = (a > 0.0).then(|| splat(still, sources, disp_fwd));
    let bwd = (a < 1.0).then(|| splat(still, sources, disp_bwd));
    let mut fluid = vec![0.0; 3 * plane];
    let mut image = still.to_vec();
    for (j, &inside) in mask.as_slice().iter().enumerate() {
        let side = |acc: &Option<Vec<f32>>| -> (f32, [f32; 3]) {
            match acc {
                Some(acc) => {
                    let s = acc[3 * plane + j];
                    if s <= 1e-6 {
                        return (0.0, [0.0; 3]);
                    }
                    (s.min(1.0), std::array::from_fn(|c| acc[c * plane + j] / s))
                }
                None => (0.0, [0.0; 3]),
            }
        };
        let ((vf, f), (vb, b)) = (side(&fwd), side(&bwd));
        // Without the other direction (frames 0 and n) its hole goes to the still.
        let (vf, vb) = (
            if fwd.is_some() { vf } else { 0.0 },
            if bwd.is_some() { vb } else { 0.0 },
        );
        let wf = vf * (a + (1.0 - a) * (1.0 - vb));
        let wb = vb * ((1.0 - a) + a * (1.0 - vf));
        let ws = 1.0 - wf - wb;
        for c in 0..3 {
            let v = wf * f[c] + wb * b[c] + ws * still[c * plane + j];
            fluid[c * plane + j] = v;
            if inside {
                image[c * plane + j] = v;
            }
        }
    }
    PixelFrame { image, fluid }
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
        let n = 10;
        let f = render_pixels(
            &still,
            &mask,
            &interior(&mask, SOURCE_MARGIN),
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
        // Inside, away from the left border, mostly the forward splat (weight 0.8) shifted by 2.
        let (x, y) = (20, 15);
        let expect = 0.8 * still[y * w + x - 2] + 0.2 * still[y * w + x + 8];
        assert!(
            (f.image[y * w + x] - expect).abs() < 1e-5,
            "{} vs {expect}",
            f.image[y * w + x]
        );
        // Frames 0 and n are the still.
        let zero = MotionField::zeros(w, h);
        let f0 = render_pixels(
            &still,
            &mask,
            &interior(&mask, SOURCE_MARGIN),
            &zero,
            &sim::euler_displacement(&neg, n),
            0,
            n,
        );
        let fn_ = render_pixels(
            &still,
            &mask,
            &interior(&mask, SOURCE_MARGIN),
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
            &interior(&mask, SOURCE_MARGIN),
            &sim::euler_displacement(&m, t),
            &sim::euler_displacement(&neg, n - t),
            t,
            n,
        );
        let y = 4;
        for x in 11..10 + t {
            // All of it from the backward splat (the pixel n - t to the right), none from the
            // still (the old blend gave half the still here: a light seam along the wall).
            let want = still[y * w + x + (n - t)];
            assert!(
                (f.image[y * w + x] - want).abs() < 1e-5,
                "x = {x}: {} vs {want}",
                f.image[y * w + x]
            );
        }
    }
}
