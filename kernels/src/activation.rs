//! Pointwise activations over whole buffers, in place and in parallel: GELU, sigmoid, tanh (the
//! last two also of a sum, in the same pass).

use rayon::prelude::*;

use crate::math::{erf, exp_neg};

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

/// `x <- 1 / (1 + e^-x)`, to about 1e-7 absolute.
pub fn sigmoid_in_place(values: &mut [f32]) {
    values.par_chunks_mut(CHUNK).for_each(sigmoid_chunk);
}

/// `x <- tanh x`, to about 2e-7 absolute.
pub fn tanh_in_place(values: &mut [f32]) {
    values.par_chunks_mut(CHUNK).for_each(tanh_chunk);
}

/// `x <- 1 / (1 + e^-(x + y))` with `y` the same length as `x` (panics otherwise): one pass
/// where an addition and [`sigmoid_in_place`] would take two.
pub fn sigmoid_of_sum_in_place(values: &mut [f32], addend: &[f32]) {
    assert_eq!(values.len(), addend.len(), "one addend per value");
    values
        .par_chunks_mut(CHUNK)
        .zip(addend.par_chunks(CHUNK))
        .for_each(|(x, y)| sigmoid_sum_chunk(x, y));
}

/// `x <- tanh(x + y)`, as [`sigmoid_of_sum_in_place`].
pub fn tanh_of_sum_in_place(values: &mut [f32], addend: &[f32]) {
    assert_eq!(values.len(), addend.len(), "one addend per value");
    values
        .par_chunks_mut(CHUNK)
        .zip(addend.par_chunks(CHUNK))
        .for_each(|(x, y)| tanh_sum_chunk(x, y));
}

/// `1 / (1 + e^-x)`: with `e = e^-|x| <= 1`, `1 / (1 + e)` for `x >= 0` and `e / (1 + e)` below,
/// with no overflow.
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    let e = exp_neg(-x.abs());
    let s = 1.0 / (1.0 + e);
    if x >= 0.0 { s } else { e * s }
}

/// `tanh x`: `tanh |x| = (1 - e) / (1 + e)` with `e = e^(-2 |x|) <= 1`, the sign put back.
#[inline(always)]
fn tanh(x: f32) -> f32 {
    let e = exp_neg(-2.0 * x.abs());
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

widest! {
    fn sigmoid_chunk(values: &mut [f32]) {
        for x in values.iter_mut() {
            *x = sigmoid(*x);
        }
    }
}

widest! {
    fn tanh_chunk(values: &mut [f32]) {
        for x in values.iter_mut() {
            *x = tanh(*x);
        }
    }
}

widest! {
    fn sigmoid_sum_chunk(values: &mut [f32], addend: &[f32]) {
        let addend = &addend[..values.len()];
        for (x, y) in values.iter_mut().zip(addend) {
            *x = sigmoid(*x + *y);
        }
    }
}

widest! {
    fn tanh_sum_chunk(values: &mut [f32], addend: &[f32]) {
        let addend = &addend[..values.len()];
        for (x, y) in values.iter_mut().zip(addend) {
            *x = tanh(*x + *y);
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
            let want = 0.5
                * x as f64
                * (1.0 + crate::testing::erf_f64(x as f64 / std::f64::consts::SQRT_2));
            assert!(
                (y as f64 - want).abs() <= 2e-7 * (1.0 + x.abs() as f64),
                "{x}: {y} vs {want}"
            );
        }
    }

    #[test]
    fn sigmoid_and_tanh_are_within_3e_7() {
        let x: Vec<f32> = (-20000..=20000).map(|i| i as f32 / 1000.0).collect();
        let (mut s, mut t) = (x.clone(), x.clone());
        sigmoid_in_place(&mut s);
        tanh_in_place(&mut t);
        for ((&x, &s), &t) in x.iter().zip(&s).zip(&t) {
            let want_s = 1.0 / (1.0 + (-(x as f64)).exp());
            assert!(
                (s as f64 - want_s).abs() < 3e-7,
                "sigmoid {x}: {s} vs {want_s}"
            );
            let want_t = (x as f64).tanh();
            assert!(
                (t as f64 - want_t).abs() < 3e-7,
                "tanh {x}: {t} vs {want_t}"
            );
        }
    }

    #[test]
    fn the_activations_of_a_sum_are_those_of_the_sum() {
        // Over several chunks, with a partial last one.
        let n = 3 * CHUNK + 77;
        let x: Vec<f32> = (0..n)
            .map(|i| ((i * 7919) % 4001) as f32 / 100.0 - 20.0)
            .collect();
        let y: Vec<f32> = (0..n)
            .map(|i| ((i * 104729) % 3001) as f32 / 500.0 - 3.0)
            .collect();
        let sum: Vec<f32> = x.iter().zip(&y).map(|(a, b)| a + b).collect();
        let (mut s, mut t) = (sum.clone(), sum);
        sigmoid_in_place(&mut s);
        tanh_in_place(&mut t);
        let (mut fs, mut ft) = (x.clone(), x);
        sigmoid_of_sum_in_place(&mut fs, &y);
        tanh_of_sum_in_place(&mut ft, &y);
        assert_eq!(fs, s);
        assert_eq!(ft, t);
    }
}
