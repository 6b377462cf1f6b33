//! Times two kernels of Depth Anything V2 Small at 518 px: the head's bilinear resize and the
//! blocked attention with its parts (6 heads, 1370 tokens, 64 per head).

mod common;

/// Prints the median of 5 runs of `f` after a warm-up.
fn time<F: FnMut()>(name: &str, f: F) {
    println!("{name}: {:.2} ms", common::median_ms(5, f));
}

fn main() {
    resize_only();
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

fn resize_only() {
    let (h, w, height, width) = (296usize, 296usize, 518usize, 518usize);
    let dense = |n_in: usize, n_out: usize| {
        let mut m = vec![0f32; n_in * n_out];
        for o in 0..n_out {
            let src = o as f64 * (n_in as f64 - 1.0) / (n_out as f64 - 1.0);
            let i0 = (src.floor() as usize).min(n_in - 1);
            let i1 = (i0 + 1).min(n_in - 1);
            let t = (src - i0 as f64) as f32;
            m[o * n_in + i0] += 1.0 - t;
            m[o * n_in + i1] += t;
        }
        m
    };
    let rows = kernels::resize::Taps::from_dense(&dense(h, height), h);
    let cols = kernels::resize::Taps::from_dense(&dense(w, width), w);
    let x: Vec<f32> = (0..32 * h * w).map(|i| (i % 977) as f32).collect();
    time("resize 32x296^2 -> 518^2", || {
        std::hint::black_box(kernels::resize::resize(&x, 32, &rows, &cols));
    });
}
