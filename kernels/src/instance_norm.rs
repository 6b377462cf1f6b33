//! Instance normalisation (`torch.nn.InstanceNorm2d(affine=False)`: per sample and channel,
//! over the plane, biased variance, eps 1e-5), the statistics in f64 and two passes.

use rayon::prelude::*;

/// Lanes of the f64 partial sums (so the reductions vectorise).
const LANES: usize = 8;

/// `(mean, 1 / sqrt(var + eps))` of one plane, `var` biased; both sums in f64 by lanes.
pub(crate) fn plane_stats(x: &[f32], eps: f32) -> (f32, f32) {
    let n = x.len().max(1) as f64;
    let mean = (lane_sum(x, |v| v as f64) / n) as f32;
    let var = (lane_sum(x, |v| ((v - mean) as f64).powi(2)) / n) as f32;
    (mean, 1.0 / (var + eps).sqrt())
}

fn lane_sum(x: &[f32], f: impl Fn(f32) -> f64) -> f64 {
    let mut lanes = [0f64; LANES];
    let mut chunks = x.chunks_exact(LANES);
    for chunk in &mut chunks {
        for (s, &v) in lanes.iter_mut().zip(chunk) {
            *s += f(v);
        }
    }
    let rest: f64 = chunks.remainder().iter().map(|&v| f(v)).sum();
    lanes.iter().sum::<f64>() + rest
}

/// `x <- (x - mean) / sqrt(var + eps)` per plane of `plane` values, then `max(0, .)` when
/// `relu`; `x` is `[B, C, H, W]` row-major, `plane = H W`.
pub fn instance_norm_in_place(x: &mut [f32], plane: usize, eps: f32, relu: bool) {
    x.par_chunks_mut(plane.max(1)).for_each(|p| {
        let (mean, inv) = plane_stats(p, eps);
        for v in p.iter_mut() {
            let y = (*v - mean) * inv;
            *v = if relu { y.max(0.0) } else { y };
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::values;

    #[test]
    fn each_plane_gets_mean_zero_and_variance_one() {
        let (planes, plane) = (3, 1000);
        let mut x: Vec<f32> = values(planes * plane, 4)
            .iter()
            .map(|v| v * 3.0 + 0.7)
            .collect();
        let orig = x.clone();
        instance_norm_in_place(&mut x, plane, 1e-5, false);
        for (p, o) in x.chunks(plane).zip(orig.chunks(plane)) {
            let mean: f64 = o.iter().map(|&v| v as f64).sum::<f64>() / plane as f64;
            let var: f64 = o.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / plane as f64;
            for (&y, &v) in p.iter().zip(o) {
                let want = (v as f64 - mean) / (var + 1e-5).sqrt();
                assert!((y as f64 - want).abs() < 1e-5, "{y} vs {want}");
            }
        }
        let mut r = orig.clone();
        instance_norm_in_place(&mut r, plane, 1e-5, true);
        assert!(r.iter().zip(&x).all(|(&r, &y)| r == y.max(0.0)));
    }
}
