//! Euler integration of a motion field into per-frame displacements, exactly as the official
//! `euler_integration` (Holynski et al., used by SLR-SFS at test time).
//!
//! Starting from each pixel centre `p = (x, y)`, one step does
//! `p += M[:, round(p_y), round(p_x)]` with round-half-to-even, in f32. A pixel whose position
//! leaves `[0, W-1] x [0, H-1]` becomes invalid for good: its position is reset to its start and
//! its displacement reported as `max(H, W) + 1` in both u and v (so every splat tap of it falls
//! outside the frame). The official code restarts from scratch for every frame (O(t) per frame,
//! O(N^2) per video); [`EulerIntegrator`] advances incrementally, one step per frame, and gives
//! bit-identical results.

use crate::MotionField;

/// Incremental Euler integrator: after `k` calls to [`step`](Self::step),
/// [`displacement`](Self::displacement) is `Euler(M, k)`.
#[derive(Clone, Debug)]
pub struct EulerIntegrator<'a> {
    motion: &'a MotionField,
    px: Vec<f32>,
    py: Vec<f32>,
    invalid: Vec<bool>,
    steps: usize,
}

impl<'a> EulerIntegrator<'a> {
    /// Starts at `Euler(M, 0) = 0`.
    pub fn new(motion: &'a MotionField) -> Self {
        let (w, h) = (motion.width(), motion.height());
        let px = (0..h).flat_map(|_| (0..w).map(|x| x as f32)).collect();
        let py = (0..h)
            .flat_map(|y| std::iter::repeat_n(y as f32, w))
            .collect();
        Self {
            motion,
            px,
            py,
            invalid: vec![false; w * h],
            steps: 0,
        }
    }

    /// Number of steps taken so far (k).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Advances one step (one frame).
    pub fn step(&mut self) {
        let (w, h) = (self.motion.width(), self.motion.height());
        let (mu, mv) = (self.motion.u(), self.motion.v());
        let (wmax, hmax) = ((w - 1) as f32, (h - 1) as f32);
        for i in 0..w * h {
            let (x, y) = (self.px[i], self.py[i]);
            let j = (y.round_ties_even() as usize) * w + x.round_ties_even() as usize;
            let (nx, ny) = (x + mu[j], y + mv[j]);
            if self.invalid[i] || nx > wmax || nx < 0.0 || ny > hmax || ny < 0.0 {
                self.invalid[i] = true;
                self.px[i] = (i % w) as f32;
                self.py[i] = (i / w) as f32;
            } else {
                self.px[i] = nx;
                self.py[i] = ny;
            }
        }
        self.steps += 1;
    }

    /// Whether each pixel has left the frame (row-major `[H, W]`).
    pub fn invalid(&self) -> &[bool] {
        &self.invalid
    }

    /// The displacement `Euler(M, k)` in pixels; invalid pixels hold `max(H, W) + 1`.
    pub fn displacement(&self) -> MotionField {
        let (w, h) = (self.motion.width(), self.motion.height());
        let out_of_frame = w.max(h) as f32 + 1.0;
        MotionField::from_fn(w, h, |x, y| {
            let i = y * w + x;
            if self.invalid[i] {
                [out_of_frame; 2]
            } else {
                [self.px[i] - x as f32, self.py[i] - y as f32]
            }
        })
    }
}

/// `Euler(M, k)`: the displacement after `k` steps (see the module doc).
pub fn euler_displacement(motion: &MotionField, k: usize) -> MotionField {
    let mut e = EulerIntegrator::new(motion);
    for _ in 0..k {
        e.step();
    }
    e.displacement()
}

/// The displacements `Euler(M, k)` for `k = 0..=n`, computed in one incremental pass and yielded
/// one at a time (memory does not grow with `n`).
pub fn euler_displacements(
    motion: &MotionField,
    n: usize,
) -> impl Iterator<Item = MotionField> + '_ {
    let mut e = EulerIntegrator::new(motion);
    (0..=n).map(move |k| {
        if k > 0 {
            e.step();
        }
        e.displacement()
    })
}

/// Random access to `Euler(M, k)` for `k = 0..=n` in any order with memory `O(sqrt(n))` fields
/// and `O(n)` steps in total for a monotone sweep: integrator states are kept every `c =
/// ceil(sqrt(n + 1))` steps and the `c` displacements of the segment last asked for are cached.
/// The loop renderers need `Euler(-M, n - t)` for `t = 0, 1, ...`, i.e. `k` descending.
#[derive(Clone, Debug)]
pub struct EulerTable<'a> {
    checkpoints: Vec<EulerIntegrator<'a>>,
    segment: usize,
    cache: Vec<MotionField>,
    stride: usize,
    n: usize,
}

impl<'a> EulerTable<'a> {
    /// Prepares `Euler(motion, k)` for `k <= n` (runs the `n` steps once).
    pub fn new(motion: &'a MotionField, n: usize) -> Self {
        let stride = ((n + 1) as f64).sqrt().ceil().max(1.0) as usize;
        let mut e = EulerIntegrator::new(motion);
        let mut checkpoints = vec![e.clone()];
        for k in 1..=n {
            e.step();
            if k % stride == 0 {
                checkpoints.push(e.clone());
            }
        }
        Self {
            checkpoints,
            segment: usize::MAX,
            cache: Vec::new(),
            stride,
            n,
        }
    }

    /// `Euler(motion, k)`; `k` must be at most `n`.
    pub fn get(&mut self, k: usize) -> MotionField {
        assert!(k <= self.n, "EulerTable::get({k}) beyond n = {}", self.n);
        let seg = k / self.stride;
        if seg != self.segment {
            let mut e = self.checkpoints[seg].clone();
            let end = ((seg + 1) * self.stride).min(self.n + 1);
            self.cache.clear();
            for j in seg * self.stride..end {
                if j > seg * self.stride {
                    e.step();
                }
                self.cache.push(e.displacement());
            }
            self.segment = seg;
        }
        self.cache[k - seg * self.stride].clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_steps_is_zero() {
        let m = MotionField::from_fn(5, 4, |_, _| [0.3, 0.2]);
        assert_eq!(euler_displacement(&m, 0), MotionField::zeros(5, 4));
    }

    #[test]
    fn uniform_flow_accumulates_and_pixels_leave_for_good() {
        let m = MotionField::from_fn(8, 3, |_, _| [1.0, 0.0]);
        let d = euler_displacement(&m, 3);
        assert_eq!(d.get(0, 1), [3.0, 0.0]);
        assert_eq!(d.get(4, 1), [3.0, 0.0]);
        // x = 5 reaches 8 > W-1 = 7 at step 3.
        assert_eq!(d.get(5, 1), [9.0, 9.0]);
    }

    #[test]
    fn rounding_is_half_to_even() {
        // Left half moves by 0.5; at x = 0.5 the lookup rounds to 0 (even), at 1.5 to 2.
        let m = MotionField::from_fn(6, 1, |x, _| {
            if x == 0 {
                [0.5, 0.0]
            } else if x == 2 {
                [2.0, 0.0]
            } else {
                [0.0, 0.0]
            }
        });
        // Pixel 0: 0 -> 0.5 -> round(0.5) = 0 -> 1.0 -> round(1.0) = 1 -> stays.
        assert_eq!(euler_displacement(&m, 2).get(0, 0), [1.0, 0.0]);
    }

    #[test]
    fn incremental_equals_from_scratch() {
        let m = MotionField::from_fn(16, 12, |x, y| {
            [
                ((x * 7 + y * 3) % 5) as f32 * 0.4 - 0.8,
                ((x + 2 * y) % 3) as f32 * 0.3 - 0.3,
            ]
        });
        for (k, d) in euler_displacements(&m, 9).enumerate() {
            assert_eq!(d, euler_displacement(&m, k), "k = {k}");
        }
    }

    #[test]
    fn table_matches_direct_integration_in_any_order() {
        let m = MotionField::from_fn(23, 17, |x, y| {
            [
                0.7 * (y as f32 * 0.3).sin(),
                0.4 * (x as f32 * 0.2).cos() - 0.1,
            ]
        });
        let n = 30;
        let mut table = EulerTable::new(&m, n);
        for k in (0..=n).rev().chain([3, 29, 0, 17]) {
            assert_eq!(table.get(k), euler_displacement(&m, k), "k = {k}");
        }
    }
}
