//! Scaled dot-product attention, `softmax(q k^T scale) v`, blocked over query rows: the scores
//! of one block of rows at a time (in cache, never the whole `N x N` matrix), the softmax in
//! place with a vectorised `exp`, then the block's output. The blocks of every head run in
//! parallel, each with single-threaded gemm calls.

use rayon::prelude::*;

use crate::gemm::{SharedMut, matmul};
use crate::math::exp_neg;

/// Query rows per block for `n` keys: as many as keep the block's scores within 1 MiB (a
/// core's L2 on the machines measured), a multiple of 16 from 16 to 256. Fewer, larger blocks
/// pack `k` and `v` fewer times: at 1370 tokens 176 rows took the attention 7-9% below blocks
/// of 64 (`attention_profile`, five sizes interleaved).
fn block_rows(n: usize) -> usize {
    ((256 * 1024 / n.max(1)).clamp(16, 256) / 16) * 16
}

/// `out [bh, n, d] = softmax(q k^T scale) v` for `bh` independent heads; `q, k, v` are
/// `[bh, n, d]` row-major.
pub fn attention(q: &[f32], k: &[f32], v: &[f32], [bh, n, d]: [usize; 3], scale: f32) -> Vec<f32> {
    let mut out = vec![0f32; bh * n * d];
    let dst = SharedMut(out.as_mut_ptr());
    let block = block_rows(n);
    let blocks = n.div_ceil(block);
    (0..bh * blocks).into_par_iter().for_each_init(
        || (vec![0f32; block * n], vec![0f32; block]),
        |(scores, inv), task| {
            let (h, b) = (task / blocks, task % blocks);
            let (r0, r1) = (b * block, ((b + 1) * block).min(n));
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

/// Lanes of the partial maxima and sums in [`softmax_row`]: two AVX-512 or four AVX2 registers,
/// so the reductions vectorise (a single running sum of floats would keep the loop scalar).
const LANES: usize = 32;

widest! {
    /// `row <- exp(row scale - max(row scale))` (unnormalised) for `scale > 0`; returns the sum.
    /// The last `len % LANES` values go through the same vector loops in a padded copy (a
    /// scalar tail was a quarter of the time at 1370 tokens).
    fn softmax_row(row: &mut [f32], scale: f32) -> f32 {
        let body_len = row.len() - row.len() % LANES;
        let (body, tail) = row.split_at_mut(body_len);
        let mut padded = [f32::NEG_INFINITY; LANES];
        padded[..tail.len()].copy_from_slice(tail);
        // `max` by comparison, not `f32::max`: no NaN handling in the loop (a NaN score gives
        // a NaN row either way, through `exp`).
        let mut lanes = [f32::NEG_INFINITY; LANES];
        for chunk in body.chunks_exact(LANES).chain(std::iter::once(&padded[..])) {
            for (m, &x) in lanes.iter_mut().zip(chunk) {
                *m = if x > *m { x } else { *m };
            }
        }
        let max = lanes.iter().fold(f32::NEG_INFINITY, |m, &x| if x > m { x } else { m }) * scale;
        let mut sums = [0f32; LANES];
        let exp_chunk = |chunk: &mut [f32], sums: &mut [f32; LANES]| {
            for (s, x) in sums.iter_mut().zip(chunk.iter_mut()) {
                *x = exp_neg(x.mul_add(scale, -max));
                *s += *x;
            }
        };
        for chunk in body.chunks_exact_mut(LANES) {
            exp_chunk(chunk, &mut sums);
        }
        // The padding's `-inf` gives `exp(-87)`, not 0: zero it before it is summed.
        let mut rest = padded;
        for (i, x) in rest.iter_mut().enumerate() {
            *x = if i < tail.len() { exp_neg(x.mul_add(scale, -max)) } else { 0.0 };
        }
        for (s, &x) in sums.iter_mut().zip(&rest) {
            *s += x;
        }
        tail.copy_from_slice(&rest[..tail.len()]);
        sums.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_attention_is_the_plain_formula() {
        // One block a head, then five (224 rows, the last 204) with a padded softmax tail.
        for (bh, n, d) in [(3, 150, 8), (2, 1100, 8)] {
            check(bh, n, d);
        }
    }

    fn check(bh: usize, n: usize, d: usize) {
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
