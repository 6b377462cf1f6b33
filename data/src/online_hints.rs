//! The motion translator's training hints, drawn online from the ground-truth motion as the
//! official `eulerian_data_motion_hint.py` (`use_online_hint`) does: 1 to 5 hint points at the
//! centres of a k-means clustering of the moving pixels, each carrying the ground-truth motion
//! at its pixel, spread by a Gaussian of random width and normalised, zero where the fluid does
//! not move.
//!
//! Runs at the clip's raw resolution, before the crop, resize and flip that the motion also goes
//! through. The official code uses scikit-learn's `KMeans` (k-means++, several restarts); here
//! one k-means++ start and Lloyd iterations on the item's RNG, so items stay reproducible.

use rand::Rng;
use sim::MotionField;

/// Pixels move when `|M| > MOVING_SPEED` (pixels per frame at the raw resolution; the official
/// constant).
pub const MOVING_SPEED: f32 = 0.216_163_5;

/// At most this many hints (the number is drawn uniformly in `1..=MAX_HINTS`).
pub const MAX_HINTS: usize = 5;

/// Draws the dense hint field of `flow` (same size, pixels per frame): zeros when fewer than
/// 10 pixels move.
///
/// With `k` hints at `p_i`, `sigma` an integer drawn in `[H / (2k), 2H / k)`:
/// `hint(x) = sum_i w_i(x) M(p_i) / sum_i w_i(x)` on moving pixels, `w_i = exp(-(|x - p_i| / sigma)^2)`.
pub fn online_hints(flow: &MotionField, rng: &mut impl Rng) -> MotionField {
    let (w, h) = (flow.width(), flow.height());
    let moving: Vec<usize> = (0..w * h)
        .filter(|&i| {
            let [u, v] = flow.get(i % w, i / w);
            (u * u + v * v).sqrt() > MOVING_SPEED
        })
        .collect();
    let mut out = MotionField::zeros(w, h);
    if moving.len() < 10 {
        return out;
    }
    let k = 1 + rng.random_range(0..MAX_HINTS);
    let points: Vec<[f32; 2]> = moving
        .iter()
        .map(|&i| [(i % w) as f32, (i / w) as f32])
        .collect();
    let centres = kmeans(&points, k, rng);
    // `int(mean)` as the official code: truncation towards zero of non-negative coordinates.
    let hints: Vec<([f32; 2], [f32; 2])> = centres
        .iter()
        .map(|c| {
            let (x, y) = ((c[0] as usize).min(w - 1), (c[1] as usize).min(h - 1));
            ([x as f32, y as f32], flow.get(x, y))
        })
        .collect();
    let lo = h / (2 * k);
    let hi = ((2 * h) as f64 / k as f64).floor() as usize;
    let sigma = if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
    .max(1) as f32;
    for &i in &moving {
        let (x, y) = ((i % w) as f32, (i / w) as f32);
        let (mut sum, mut norm) = ([0.0f32; 2], 0.0f32);
        for (p, m) in &hints {
            let d = ((x - p[0]).powi(2) + (y - p[1]).powi(2)).sqrt() / sigma;
            let wgt = (-d * d).exp();
            sum[0] += wgt * m[0];
            sum[1] += wgt * m[1];
            norm += wgt;
        }
        let norm = if norm == 0.0 { 1.0 } else { norm };
        out.set(i % w, i / w, [sum[0] / norm, sum[1] / norm]);
    }
    out
}

/// `k` cluster centres of `points` (k-means++ seeding, then Lloyd iterations until the
/// assignment is stable or 100 iterations).
fn kmeans(points: &[[f32; 2]], k: usize, rng: &mut impl Rng) -> Vec<[f32; 2]> {
    let dist2 = |a: &[f32; 2], b: &[f32; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let mut centres = vec![points[rng.random_range(0..points.len())]];
    let mut nearest: Vec<f32> = points.iter().map(|p| dist2(p, &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().map(|&d| d as f64).sum();
        let next = if total <= 0.0 {
            rng.random_range(0..points.len())
        } else {
            let mut r = rng.random::<f64>() * total;
            let mut pick = points.len() - 1;
            for (i, &d) in nearest.iter().enumerate() {
                r -= d as f64;
                if r <= 0.0 {
                    pick = i;
                    break;
                }
            }
            pick
        };
        let c = points[next];
        for (n, p) in nearest.iter_mut().zip(points) {
            *n = n.min(dist2(p, &c));
        }
        centres.push(c);
    }
    let mut labels = vec![usize::MAX; points.len()];
    for _ in 0..100 {
        let mut changed = false;
        for (l, p) in labels.iter_mut().zip(points) {
            let best = (0..k)
                .min_by(|&a, &b| dist2(p, &centres[a]).total_cmp(&dist2(p, &centres[b])))
                .unwrap_or(0);
            if *l != best {
                *l = best;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        let mut sums = vec![[0.0f64; 3]; k];
        for (l, p) in labels.iter().zip(points) {
            sums[*l][0] += p[0] as f64;
            sums[*l][1] += p[1] as f64;
            sums[*l][2] += 1.0;
        }
        for (c, s) in centres.iter_mut().zip(&sums) {
            if s[2] > 0.0 {
                *c = [(s[0] / s[2]) as f32, (s[1] / s[2]) as f32];
            }
        }
    }
    centres
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn hints_follow_the_motion_and_vanish_where_still() {
        // Left half flows right at 2 px/frame, right half still.
        let flow = MotionField::from_fn(64, 48, |x, _| if x < 32 { [2.0, 0.0] } else { [0.0; 2] });
        for seed in 0..10 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let h = online_hints(&flow, &mut rng);
            for y in 0..48 {
                for x in 0..64 {
                    let [u, v] = h.get(x, y);
                    if x < 32 {
                        assert!((u - 2.0).abs() < 1e-4 && v.abs() < 1e-4, "{u} {v}");
                    } else {
                        assert_eq!([u, v], [0.0, 0.0]);
                    }
                }
            }
        }
    }

    #[test]
    fn hints_blend_between_clusters_and_still_flow_gives_none() {
        let flow = MotionField::from_fn(80, 40, |x, _| {
            if x < 20 {
                [1.0, 0.0]
            } else if x >= 60 {
                [0.0, -1.0]
            } else {
                [0.0; 2]
            }
        });
        let mut two = false;
        for seed in 0..20 {
            let h = online_hints(&flow, &mut ChaCha8Rng::seed_from_u64(seed));
            let [u, v] = h.get(70, 20);
            // Every value mixes the motions at the hint points: (1, 0), (0, -1), or (0, 0) for
            // a single cluster whose centre falls between the regions.
            assert!(u >= -1e-5 && v <= 1e-5 && u - v <= 1.0 + 1e-4, "{u} {v}");
            two |= h.get(5, 20)[0] > 0.9 && h.get(75, 20)[1] < -0.9;
        }
        assert!(two, "some draw places a hint in each moving region");
        let still = MotionField::zeros(16, 16);
        let h = online_hints(&still, &mut ChaCha8Rng::seed_from_u64(0));
        assert!(h.as_planar().iter().all(|&v| v == 0.0));
    }
}
