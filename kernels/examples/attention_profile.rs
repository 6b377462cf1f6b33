//! Times the blocked attention and its parts at Depth Anything V2 Small's shape
//! (6 heads, 1370 tokens, 64 per head): `cargo run --example attention_profile -p kernels`.

use std::time::Instant;

fn time<F: FnMut()>(name: &str, mut f: F) {
    f();
    let mut v: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    v.sort_by(|a, b| a.total_cmp(b));
    println!("{name}: {:.2} ms", v[2] * 1e3);
}

fn main() {
    softmax_only();
    let (bh, n, d) = (6, 1370, 64);
    let val = |i: usize| ((i * 7919 % 2003) as f32 / 1001.5) - 1.0;
    let q: Vec<f32> = (0..bh * n * d).map(val).collect();
    time("attention [6, 1370, 64]", || {
        std::hint::black_box(kernels::attention::attention(&q, &q, &q, [bh, n, d], 0.125));
    });
    let mut scores = vec![0f32; 64 * n];
    let mut out = vec![0f32; 64 * d];
    let blocks = 6 * n.div_ceil(64);
    time("q k^T, one 64-row block x all blocks, 1 thread", || {
        for _ in 0..blocks {
            unsafe {
                kernels::gemm::matmul(
                    [64, n, d],
                    scores.as_mut_ptr(),
                    n,
                    false,
                    (q.as_ptr(), d, 1),
                    (q.as_ptr(), 1, d),
                    false,
                );
            }
        }
    });
    time("p v, one 64-row block x all blocks, 1 thread", || {
        for _ in 0..blocks {
            unsafe {
                kernels::gemm::matmul(
                    [64, d, n],
                    out.as_mut_ptr(),
                    d,
                    false,
                    (scores.as_ptr(), n, 1),
                    (q.as_ptr(), d, 1),
                    false,
                );
            }
        }
    });
}

#[allow(dead_code)]
fn softmax_only() {
    let n = 1370;
    let mut s: Vec<f32> = (0..6 * n * n).map(|i| ((i * 7919 % 2003) as f32 / 1001.5) - 1.0).collect();
    time("softmax rows 6x1370x1370, 1 thread", || {
        for row in s.chunks_exact_mut(n) {
            std::hint::black_box(kernels::attention::tmp_softmax(row, 0.125));
        }
    });
}
