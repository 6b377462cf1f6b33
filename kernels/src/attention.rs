//! Scaled dot-product attention, `softmax(q k^T scale) v`, blocked over query rows: the scores
//! of one block of rows at a time (in cache, never the whole `N x N` matrix), the softmax in
//! place with a vectorised `exp`, then the block's output. The blocks of every head run in
//! parallel, each with single-threaded gemm calls.

use rayon::prelude::*;

use crate::gemm::{SharedMut, matmul};

/// Query rows per block.
const BLOCK: usize = 64;

/// `out [bh, n, d] = softmax(q k^T scale) v` for `bh` independent heads; `q, k, v` are
/// `[bh, n, d]` row-major.
pub fn attention(q: &[f32], k: &[f32], v: &[f32], [bh, n, d]: [usize; 3], scale: f32) -> Vec<f32> {
    let mut out = vec![0f32; bh * n * d];
    let dst = SharedMut(out.as_mut_ptr());
    let blocks = n.div_ceil(BLOCK);
    (0..bh * blocks).into_par_iter().for_each_init(
        || vec![0f32; BLOCK * n],
        |scores, task| {
            let (h, b) = (task / blocks, task % blocks);
            let (r0, r1) = (b * BLOCK, ((b + 1) * BLOCK).min(n));
            let rows = r1 - r0;
            let (qh, kh, vh) = (&q[h * n * d..], &k[h * n * d..], &v[h * n * d..]);
            // SAFETY: the operands address `rows x d`, `d x n` (k transposed by its strides),
            // `rows x n` and `n x d` values inside their slices; each task writes its own rows
            // of `out`.
            unsafe {
                matmul(
                    [rows, n, d],
                    scores.as_mut_ptr(),
                    n,
                    false,
                    (qh[r0 * d..].as_ptr(), d, 1),
                    (kh.as_ptr(), 1, d),
                    false,
                );
            }
            let mut inv = [0f32; BLOCK];
            for (r, row) in scores.chunks_exact_mut(n).take(rows).enumerate() {
                inv[r] = 1.0 / softmax_row(row, scale);
            }
            let o = unsafe { dst.get().add((h * n + r0) * d) };
            unsafe {
                matmul(
                    [rows, d, n],
                    o,
                    d,
                    false,
                    (scores.as_ptr(), n, 1),
                    (vh.as_ptr(), d, 1),
                    false,
                );
            }
            // SAFETY: this task's rows of `out`.
            let o = unsafe { std::slice::from_raw_parts_mut(o, rows * d) };
            for (r, orow) in o.chunks_exact_mut(d).enumerate() {
                orow.iter_mut().for_each(|x| *x *= inv[r]);
            }
        },
    );
    out
}

widest! {
    /// `row <- exp(row scale - max(row scale))` (unnormalised); returns the sum.
    fn softmax_row(row: &mut [f32], scale: f32) -> f32 {
        let max = row.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x)) * scale;
        let mut sum = 0f32;
        for x in row.iter_mut() {
            *x = exp_neg(*x * scale - max);
            sum += *x;
        }
        sum
    }
}

/// `e^x` for `x <= 0` (softmax arguments), to about 2 ulp (Cephes' `expf`): `x = n ln 2 + r`
/// with `ln 2` split in two so that `r` is exact, `e^r` by a degree-7 polynomial, `2^n` in the
/// exponent bits. Branch-free, so loops over it vectorise; below -87 it is 0 or subnormal-free.
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    let x = x.max(-87.0);
    let n = (x * std::f32::consts::LOG2_E).round_ties_even();
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let r2 = r * r;
    let p = (((((1.987_569_1e-4 * r + 1.398_2e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 0.166_666_65)
        * r
        + 0.5)
        * r2
        + r
        + 1.0;
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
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
    fn blocked_attention_is_the_plain_formula() {
        let (bh, n, d) = (3, 150, 8);
        let val = |i: usize, s: usize| (((i * 7919 + s * 104729) % 2003) as f32 / 1001.5) - 1.0;
        let q: Vec<f32> = (0..bh * n * d).map(|i| val(i, 1) * 2.0).collect();
        let k: Vec<f32> = (0..bh * n * d).map(|i| val(i, 2) * 2.0).collect();
        let v: Vec<f32> = (0..bh * n * d).map(|i| val(i, 3)).collect();
        let scale = 0.35;
        let ours = attention(&q, &k, &v, [bh, n, d], scale);
        for h in 0..bh {
            for i in 0..n {
                let s: Vec<f64> = (0..n)
                    .map(|j| {
                        (0..d)
                            .map(|c| q[(h * n + i) * d + c] as f64 * k[(h * n + j) * d + c] as f64)
                            .sum::<f64>()
                            * scale as f64
                    })
                    .collect();
                let m = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let e: Vec<f64> = s.iter().map(|x| (x - m).exp()).collect();
                let z: f64 = e.iter().sum();
                for c in 0..d {
                    let want: f64 = (0..n)
                        .map(|j| e[j] * v[(h * n + j) * d + c] as f64)
                        .sum::<f64>()
                        / z;
                    let got = ours[(h * n + i) * d + c] as f64;
                    assert!((got - want).abs() < 1e-5, "{h} {i} {c}: {got} vs {want}");
                }
            }
        }
    }
}
