//! The fully connected layer `y = x W + b` (a ViT's projections and MLP) as one parallel gemm
//! into an output filled with the bias, with no copy of either operand.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::gemm::matmul;
use crate::scratch;

/// `x w + bias`.
///
/// # Shapes
/// `x [n, k]`, `w [k, m]`, `bias [m]`, all row-major -> `[n, m]` row-major. Panics when a slice
/// is shorter than its shape.
pub fn linear(x: &[f32], w: &[f32], bias: Option<&[f32]>, [n, k, m]: [usize; 3]) -> Vec<f32> {
    let (x, w) = (&x[..n * k], &w[..k * m]);
    let bias = bias.map(|b| &b[..m]);
    let write = |out: &mut [MaybeUninit<f32>]| {
        if let Some(bias) = bias {
            out.par_chunks_mut(m.max(1)).for_each(|row| {
                for (o, &b) in row.iter_mut().zip(bias) {
                    *o = MaybeUninit::new(b);
                }
            });
        }
        // SAFETY: `x` and `w` hold the row-major matrices the strides address, `out` (`n m`
        // values, borrowed mutably) overlaps neither; gemm reads the output only when told to
        // accumulate, which is where the bias was written first.
        unsafe {
            matmul(
                [n, m, k],
                out.as_mut_ptr().cast::<f32>(),
                m,
                bias.is_some(),
                (x.as_ptr(), k, 1),
                (w.as_ptr(), m, 1),
                true,
            );
        }
    };
    // SAFETY: the gemm writes every value of the `n x m` output.
    unsafe { scratch::written_by(n * m, write) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layer_is_x_w_plus_b() {
        for [n, k, m] in [[37, 19, 23], [1, 5, 3], [200, 64, 130]] {
            let x: Vec<f32> = (0..n * k)
                .map(|i| ((i * 37) % 101) as f32 / 50.0 - 1.0)
                .collect();
            let w: Vec<f32> = (0..k * m)
                .map(|i| ((i * 53) % 97) as f32 / 48.0 - 1.0)
                .collect();
            let b: Vec<f32> = (0..m).map(|i| i as f32 * 0.25 - 2.0).collect();
            for bias in [Some(&b[..]), None] {
                let y = linear(&x, &w, bias, [n, k, m]);
                for i in 0..n {
                    for j in 0..m {
                        let want: f64 = (0..k)
                            .map(|p| x[i * k + p] as f64 * w[p * m + j] as f64)
                            .sum::<f64>()
                            + bias.map_or(0.0, |b| b[j] as f64);
                        assert!((y[i * m + j] as f64 - want).abs() < 1e-4, "{n}x{k}x{m}");
                    }
                }
            }
        }
    }
}
