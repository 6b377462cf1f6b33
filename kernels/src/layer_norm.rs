//! Layer normalisation over the last dimension (a ViT's `nn.LayerNorm`): per row its mean and
//! biased variance, then `(x - mean) / sqrt(var + eps) * weight + bias`, in one parallel pass
//! over the rows.

use rayon::prelude::*;

/// Rows per parallel task.
const ROWS: usize = 64;

/// `LayerNorm(x)` of the rows of `x [rows, C]` (row-major, `C = weight.len() = bias.len()`),
/// sums in f32 over eight lanes in a fixed order. Panics when `x` is no whole number of rows.
pub fn layer_norm(x: &[f32], weight: &[f32], bias: &[f32], eps: f32) -> Vec<f32> {
    let c = weight.len();
    assert!(
        c > 0 && bias.len() == c && x.len().is_multiple_of(c),
        "rows of weight.len() values"
    );
    let mut out = vec![0.0f32; x.len()];
    out.par_chunks_mut(ROWS * c)
        .zip(x.par_chunks(ROWS * c))
        .for_each(|(dst, src)| rows(src, weight, bias, eps, dst));
    out
}

widest! {
    fn rows(src: &[f32], weight: &[f32], bias: &[f32], eps: f32, dst: &mut [f32]) {
        let c = weight.len();
        for (x, y) in src.chunks_exact(c).zip(dst.chunks_exact_mut(c)) {
            let mean = sum(x) / c as f32;
            let mut lanes = [0.0f32; 8];
            let (body, tail) = x.as_chunks::<8>();
            for v in body {
                for l in 0..8 {
                    let d = v[l] - mean;
                    lanes[l] += d * d;
                }
            }
            let var = (lanes.iter().sum::<f32>()
                + tail.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>())
                / c as f32;
            let inv = 1.0 / (var + eps).sqrt();
            let (weight, bias, y) = (&weight[..c], &bias[..c], &mut y[..c]);
            for j in 0..c {
                y[j] = (x[j] - mean) * inv * weight[j] + bias[j];
            }
        }
    }
}

/// `sum x` over eight lanes, then the lanes and the tail in order.
#[inline(always)]
fn sum(x: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (body, tail) = x.as_chunks::<8>();
    for v in body {
        for l in 0..8 {
            lanes[l] += v[l];
        }
    }
    lanes.iter().sum::<f32>() + tail.iter().sum::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_normalised_then_scaled_and_shifted() {
        for c in [384, 13, 1] {
            let n = 3 * ROWS + 5;
            let x: Vec<f32> = (0..n * c)
                .map(|i| ((i * 7919) % 2003) as f32 / 100.0 - 9.0)
                .collect();
            let w: Vec<f32> = (0..c).map(|j| 0.5 + j as f32 / c as f32).collect();
            let b: Vec<f32> = (0..c).map(|j| j as f32 * 0.01 - 0.1).collect();
            let y = layer_norm(&x, &w, &b, 1e-6);
            for (row, got) in x.chunks_exact(c).zip(y.chunks_exact(c)) {
                let mean = row.iter().map(|&v| v as f64).sum::<f64>() / c as f64;
                let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / c as f64;
                for j in 0..c {
                    let want =
                        (row[j] as f64 - mean) / (var + 1e-6).sqrt() * w[j] as f64 + b[j] as f64;
                    assert!(
                        (got[j] as f64 - want).abs() < 1e-4,
                        "{c}: {} vs {want}",
                        got[j]
                    );
                }
            }
        }
    }
}
