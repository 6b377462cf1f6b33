//! Scaled dot-product attention, `softmax(q k^T scale) v`, blocked over query rows: the scores
//! of one block of rows at a time (in cache, never the whole `N x N` matrix), the softmax in
//! place with a vectorised `exp`, then the block's output. The blocks of every head run in
//! parallel, each with single-threaded gemm calls.

use rayon::prelude::*;

use crate::gemm::{SharedMut, matmul};
use crate::math::exp_neg;

/// Query rows per block for `n` keys: as few blocks of at most [`MAX_BLOCK`] rows as there can
/// be, of even size (a multiple of 16). Each block packs all of `k` and `v` for its two products,
/// so larger blocks pack them fewer times, while their scores (`rows x n`) outgrow a core's L2
/// (1 MiB) into L3: at 1370 tokens 352 rows (4 blocks) took the attention 2% below the 176 that
/// kept the scores within 1 MiB, at 2738 tokens 352 rows 9-11% below 80 (6 heads of 64, sizes
/// interleaved in one process); 512 rows were no better, and 768 or more slower at 2738.
fn block_rows(n: usize) -> usize {
    let blocks = n.div_ceil(MAX_BLOCK).max(1);
    n.div_ceil(blocks).div_ceil(16).max(1) * 16
}

/// The most query rows a block of [`blocked`] takes.
const MAX_BLOCK: usize = 384;

/// `out [bh, n, d] = softmax(q k^T scale) v` for `bh` independent heads; `q, k, v` are
/// `[bh, n, d]` row-major.
pub fn attention(q: &[f32], k: &[f32], v: &[f32], [bh, n, d]: [usize; 3], scale: f32) -> Vec<f32> {
    let layout = Layout {
        batch: 0,
        head: n * d,
        row: d,
    };
    let mut out = vec![0f32; bh * n * d];
    blocked(
        [q, k, v],
        [layout; 3],
        &mut out,
        layout,
        [1, bh, n, d],
        scale,
    );
    out
}

/// [`attention`] of a ViT's tokens as its fused projection gives them: `qkv [B, N, 3, heads,
/// d]` (the queries, keys and values of a token side by side, each `heads x d`), read in place
/// through their strides; returns `[B, N, heads, d]`, the tokens' layout, so that neither the
/// heads nor the output are copied to or from a head-major layout.
pub fn attention_tokens(qkv: &[f32], [b, n, heads, d]: [usize; 4], scale: f32) -> Vec<f32> {
    let c = heads * d;
    let input = Layout {
        batch: n * 3 * c,
        head: d,
        row: 3 * c,
    };
    let parts = [0, c, 2 * c].map(|start| qkv.get(start..).unwrap_or_default());
    let mut out = vec![0f32; b * n * c];
    let output = Layout {
        batch: n * c,
        head: d,
        row: c,
    };
    blocked(parts, [input; 3], &mut out, output, [b, heads, n, d], scale);
    out
}

/// Where one operand's `[n, d]` matrix of image `i` and head `h` is in its slice: row `r`
/// starts at `i batch + h head + r row` (its `d` values contiguous).
#[derive(Clone, Copy)]
struct Layout {
    batch: usize,
    head: usize,
    row: usize,
}

impl Layout {
    /// The index one past the last value of `[b, heads, n, d]` addressed.
    fn end(&self, [b, heads, n, d]: [usize; 4]) -> usize {
        if b * heads * n * d == 0 {
            return 0;
        }
        (b - 1) * self.batch + (heads - 1) * self.head + (n - 1) * self.row + d
    }
}

/// The blocked attention: for every (image, head, block of query rows), in parallel, the
/// block's scores by one gemm, the softmax in place, the block's output by a second gemm, its
/// rows scaled by the softmax's normalisers. Panics when a layout addresses a value past its
/// slice, or when two heads' rows of `out` would overlap.
fn blocked(
    qkv: [&[f32]; 3],
    layouts: [Layout; 3],
    out: &mut [f32],
    out_layout: Layout,
    dims: [usize; 4],
    scale: f32,
) {
    let [b, heads, n, d] = dims;
    for (x, layout) in qkv.iter().zip(&layouts) {
        assert!(
            layout.end(dims) <= x.len(),
            "an operand too short for its layout"
        );
    }
    assert!(
        out_layout.end(dims) <= out.len(),
        "the output too short for its layout"
    );
    assert!(
        (out_layout.row >= d || n <= 1) && (out_layout.head >= d || heads <= 1),
        "overlapping output rows"
    );
    let block = block_rows(n);
    let blocks = n.div_ceil(block);
    let dst = SharedMut(out.as_mut_ptr());
    (0..b * heads * blocks).into_par_iter().for_each_init(
        || (vec![0f32; block * n], vec![0f32; block]),
        |(scores, inv), task| {
            let (image, h, blk) = (
                task / (heads * blocks),
                task / blocks % heads,
                task % blocks,
            );
            let (r0, r1) = (blk * block, ((blk + 1) * block).min(n));
            let rows = r1 - r0;
            let [q, k, v] = [0, 1, 2].map(|i| {
                let l = layouts[i];
                (qkv[i][image * l.batch + h * l.head..].as_ptr(), l.row)
            });
            let o_rs = out_layout.row;
            // SAFETY: the operands address `rows x d` (rows `r0..r1` of q), `d x n` (k
            // transposed by its strides), `rows x n` and `n x d` values inside their slices
            // (asserted above); each task writes its own rows of `out` (asserted not to
            // overlap), which no input aliases (`out` is borrowed mutably).
            let o = unsafe {
                dst.get()
                    .add(image * out_layout.batch + h * out_layout.head + r0 * o_rs)
            };
            unsafe {
                matmul(
                    [rows, n, d],
                    scores.as_mut_ptr(),
                    n,
                    false,
                    (q.0.add(r0 * q.1), q.1, 1),
                    (k.0, 1, k.1),
                    false,
                );
            }
            for (r, row) in scores.chunks_exact_mut(n).take(rows).enumerate() {
                inv[r] = 1.0 / softmax_row(row, scale);
            }
            // SAFETY: as above.
            unsafe {
                matmul(
                    [rows, d, n],
                    o,
                    o_rs,
                    false,
                    (scores.as_ptr(), n, 1),
                    (v.0, v.1, 1),
                    false,
                );
            }
            for (r, &inv) in inv.iter().take(rows).enumerate() {
                // SAFETY: row `r` of this task's block of `out`.
                let orow = unsafe { std::slice::from_raw_parts_mut(o.add(r * o_rs), d) };
                orow.iter_mut().for_each(|x| *x *= inv);
            }
        },
    );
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
        // One block a head, then three (368 rows, the last 364) with a padded softmax tail.
        for (bh, n, d) in [(3, 150, 8), (2, 1100, 8)] {
            check(bh, n, d);
        }
    }

    #[test]
    fn token_layout_is_the_head_major_attention() {
        // Two images of three heads: one block a head, then a padded softmax tail.
        let (b, heads, n, d) = (2, 3, 290, 8);
        let c = heads * d;
        let qkv: Vec<f32> = (0..b * n * 3 * c)
            .map(|i| (((i * 7919) % 2003) as f32 / 1001.5 - 1.0) * 2.0)
            .collect();
        // `[B, N, 3, heads, d]` -> three `[B heads, N, d]`.
        let part = |p: usize| -> Vec<f32> {
            let mut v = Vec::with_capacity(b * heads * n * d);
            for i in 0..b {
                for h in 0..heads {
                    for t in 0..n {
                        let at = ((i * n + t) * 3 + p) * c + h * d;
                        v.extend_from_slice(&qkv[at..at + d]);
                    }
                }
            }
            v
        };
        let want = attention(&part(0), &part(1), &part(2), [b * heads, n, d], 0.3);
        let got = attention_tokens(&qkv, [b, n, heads, d], 0.3);
        for i in 0..b {
            for h in 0..heads {
                for t in 0..n {
                    for e in 0..d {
                        let w = want[((i * heads + h) * n + t) * d + e];
                        let g = got[(i * n + t) * c + h * d + e];
                        assert_eq!(g, w, "{i} {h} {t} {e}");
                    }
                }
            }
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
