//! Elementary functions written so that loops over them vectorise (branch-free, no calls):
//! the kernels' `exp` and `erf`.

/// `e^x` for `x <= 0` (softmax arguments), to about 2 ulp (Cephes' `expf`): `x = n ln 2 + r`
/// with `ln 2` split in two so that `r` is exact, `e^r` by a degree-7 polynomial, `2^n` in the
/// exponent bits. Branch-free, so loops over it vectorise; below -87 it is 0 or subnormal-free.
/// The reduction and the polynomial are fused multiply-adds: single instructions in the
/// kernels' AVX2 + FMA and AVX-512 builds (and on aarch64), a library call in the SSE2 one.
#[inline(always)]
pub(crate) fn exp_neg(x: f32) -> f32 {
    // Adding 1.5 * 2^23 rounds to an integer (ties to even) held in the low mantissa bits:
    // `n` as a float by subtracting it again, as an integer by subtracting the bits.
    const SHIFTER: f32 = 12_582_912.0;
    let x = x.max(-87.0);
    let t = x.mul_add(std::f32::consts::LOG2_E, SHIFTER);
    let n = t - SHIFTER;
    let r = n.mul_add(2.121_944_4e-4, n.mul_add(-0.693_359_4, x));
    let p = 1.987_569_1e-4f32
        .mul_add(r, 1.398_2e-3)
        .mul_add(r, 8.333_452e-3)
        .mul_add(r, 4.166_579_6e-2)
        .mul_add(r, 0.166_666_65)
        .mul_add(r, 0.5)
        .mul_add(r * r, r)
        + 1.0;
    let n_int = t.to_bits().wrapping_sub(SHIFTER.to_bits());
    p * f32::from_bits(n_int.wrapping_add(127) << 23)
}

/// `erf(x)` to 5e-7 absolute in f32 (Abramowitz and Stegun 7.1.26, 1.5e-7 in exact arithmetic:
/// `1 - (a1 t + ... + a5 t^5) e^(-x^2)`, `t = 1 / (1 + p |x|)`, the sign put back), branch-free.
#[inline(always)]
pub(crate) fn erf(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = ((((1.061_405_4 * t - 1.453_152_1) * t + 1.421_413_8) * t - 0.284_496_74) * t
        + 0.254_829_6)
        * t;
    let y = 1.0 - poly * exp_neg(-a * a);
    y.copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_within_a_few_ulp() {
        let mut worst = 0f32;
        for i in 0..=87_000 {
            let x = -(i as f32) / 1000.0;
            let (ours, std) = (exp_neg(x), x.exp());
            worst = worst.max(((ours - std) / std).abs());
        }
        assert!(worst < 1e-6, "{worst}");
    }

    #[test]
    fn erf_is_within_5e_7() {
        let mut worst = 0f64;
        for i in -6000..=6000 {
            let x = i as f64 / 1000.0;
            let want = crate::testing::erf_f64(x);
            worst = worst.max((erf(x as f32) as f64 - want).abs());
        }
        assert!(worst < 5e-7, "{worst}");
    }
}
