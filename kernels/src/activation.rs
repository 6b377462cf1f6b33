//! Pointwise activations over whole buffers, in place and in parallel.

use rayon::prelude::*;

use crate::math::erf;

/// Floats per parallel task.
const CHUNK: usize = 1 << 14;

/// `x <- x Φ(x) = x (1 + erf(x / √2)) / 2`, PyTorch's exact (erf) GELU, to 2.5e-7 of `|x|`.
pub fn gelu_in_place(values: &mut [f32]) {
    values.par_chunks_mut(CHUNK).for_each(gelu_chunk);
}

widest! {
    fn gelu_chunk(values: &mut [f32]) {
        for x in values.iter_mut() {
            *x *= 0.5 * (1.0 + erf(*x * std::f32::consts::FRAC_1_SQRT_2));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gelu_is_x_times_the_normal_cdf() {
        let mut v: Vec<f32> = (-8000..=8000).map(|i| i as f32 / 1000.0).collect();
        let x = v.clone();
        gelu_in_place(&mut v);
        for (&x, &y) in x.iter().zip(&v) {
            let want =
                0.5 * x as f64 * (1.0 + crate::testing::erf_f64(x as f64 / std::f64::consts::SQRT_2));
            assert!((y as f64 - want).abs() <= 2e-7 * (1.0 + x.abs() as f64), "{x}: {y} vs {want}");
        }
    }
}
