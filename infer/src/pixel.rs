//! The weight-free cinemagraph renderer: Eulerian softmax splatting of the photo's own pixels,
//! forward and backward in time with the symmetric loop blend, holes filled from the still, and
//! everything outside the fluid mask static.
//!
//! Frame `t` of `n`: `S = splat(a x, Euler(M, t)) + splat((1 - a) x, Euler(-M, n - t))` with
//! `a = 1 - t / n` and `x = [rgb, 1]` restricted to the fluid, then
//! `fluid = (S_rgb + h I0) / (S_w + h)` with `h = max(0, 1 - S_w)` (a pixel that received less
//! than one pixel's worth of weight is completed from the still, so holes never show), and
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

/// Renders one frame from the displacements `D_f = Euler(M, t)` and `D_b = Euler(-M, n - t)`.
///
/// `still`: planar `[3, H, W]` in [0, 1]; `mask`: the fluid (only it moves).
pub fn render_pixels(
    still: &[f32],
    mask: &Mask,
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
    let mut acc = vec![0.0f32; 4 * plane];
    for (disp, weight) in [(disp_fwd, a), (disp_bwd, 1.0 - a)] {
        if weight <= 0.0 {
            continue;
        }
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
                let k = k * weight;
                for c in 0..3 {
                    acc[c * plane + j] += k * still[c * plane + i];
                }
                acc[3 * plane + j] += k;
            }
        }
    }
    let mut fluid = vec![0.0; 3 * plane];
    let mut image = still.to_vec();
    for (j, &inside) in mask.as_slice().iter().enumerate() {
        let s = acc[3 * plane + j];
        let hole = (1.0 - s).max(0.0);
        for c in 0..3 {
            let v = (acc[c * plane + j] + hole * still[c * plane + j]) / (s + hole);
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
            &zero,
            &sim::euler_displacement(&neg, n),
            0,
            n,
        );
        let fn_ = render_pixels(&still, &mask, &sim::euler_displacement(&m, n), &zero, n, n);
        assert_eq!(f0.image, still);
        assert_eq!(fn_.image, still);
    }
}
