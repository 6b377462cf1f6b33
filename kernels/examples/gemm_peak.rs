//! The matrix product's rate on this machine (`kernels::gemm::matmul`, the gemm crate on the
//! rayon pool), the ceiling every convolution algorithm here ends in: `cargo run -p kernels
//! --release --example gemm_peak -- [REPEATS]`. Prints GFLOP/s (2 per multiply-add) of square
//! and convolution-like products on all of the pool's threads and on one.
mod common;

use std::time::Instant;

use common::median;
use kernels::gemm::matmul;

fn main() {
    let repeats = common::repeats(11);
    for [m, n, k] in [
        [1024, 1024, 1024],
        [2048, 2048, 2048],
        [256, 4096, 1152],
        [64, 16384, 576],
        // F(4x4, 3x3)'s per-point products of a band (256 tiles): 128 -> 64, 128 -> 128,
        // 64 -> 32 and 256 -> 256 channels.
        [64, 256, 128],
        [128, 256, 128],
        [32, 256, 64],
        [256, 256, 256],
        // The same of a band of 64 tiles (since 2026-12-24): 128 -> 64, 128 -> 32, 256 -> 128.
        [64, 64, 128],
        [32, 64, 128],
        [128, 64, 256],
        // Depth Anything V2 Small at 518 (1370 tokens, 384 wide): the MLP's two products and
        // one block of 64 query rows of the attention (scores, then the weighted values).
        [1370, 1536, 384],
        [1370, 384, 1536],
        [64, 1370, 64],
        [64, 64, 1370],
    ] {
        let lhs: Vec<f32> = (0..m * k).map(|i| (i % 97) as f32 * 0.01).collect();
        let rhs: Vec<f32> = (0..k * n).map(|i| (i % 89) as f32 * 0.01).collect();
        let mut dst = vec![0.0f32; m * n];
        let mut row = format!("[{m}, {k}] x [{k}, {n}]");
        for parallel in [true, false] {
            let times: Vec<f64> = (0..repeats)
                .map(|_| {
                    let t = Instant::now();
                    // SAFETY: the three buffers hold the row-major matrices the strides address,
                    // and `dst` overlaps neither input.
                    unsafe {
                        matmul(
                            [m, n, k],
                            dst.as_mut_ptr(),
                            n,
                            false,
                            (lhs.as_ptr(), k, 1),
                            (rhs.as_ptr(), n, 1),
                            parallel,
                        );
                    }
                    t.elapsed().as_secs_f64()
                })
                .collect();
            let rate = 2.0 * (m * n * k) as f64 / median(times) / 1e9;
            let threads = if parallel {
                rayon::current_num_threads()
            } else {
                1
            };
            row.push_str(&format!("  {threads} thread(s) {rate:.1} GFLOP/s"));
        }
        println!("{row}");
    }
}
