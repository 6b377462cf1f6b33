//! Times RAFT's ConvGRU convolutions (1x5 and 5x1, 384 input channels, at `slr bench`'s
//! 256x448 pair: a 32x56 map) by F(4, 5) along one axis, kernels transformed before as
//! inference keeps them, against im2col + gemm: `cargo run -p kernels --release --example
//! gru_convs -- [REPEATS] [BAND TILES]`.
mod common;

use std::time::Instant;

use common::{median, relative_diff};
use kernels::ConvShape;
use kernels::dispatch::{Algorithm, conv2d_with, transformed_kernel};

fn main() {
    let repeats = common::repeats(21);
    for (c_out, kernel, padding) in [
        (256, [1, 5], [0, 2]),
        (128, [1, 5], [0, 2]),
        (256, [5, 1], [2, 0]),
        (128, [5, 1], [2, 0]),
    ] {
        let shape = ConvShape {
            input: [1, 384, 32, 56],
            c_out,
            kernel,
            stride: [1, 1],
            padding,
            dilation: [1, 1],
        };
        let x: Vec<f32> = (0..384 * 32 * 56).map(|i| (i % 97) as f32 * 0.01).collect();
        let w: Vec<f32> = (0..c_out * 384 * 5)
            .map(|i| (i % 83) as f32 * 0.001)
            .collect();
        let mut line = Vec::new();
        let mut im2col = Vec::new();
        let kept = transformed_kernel(&w, &shape, Algorithm::WinogradLine);
        for _ in 0..repeats {
            let t = Instant::now();
            std::hint::black_box(conv2d_with(
                Algorithm::WinogradLine,
                &x,
                &w,
                kept.as_deref(),
                None,
                &shape,
            ));
            line.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            std::hint::black_box(conv2d_with(Algorithm::Im2col, &x, &w, None, None, &shape));
            im2col.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let a = conv2d_with(
            Algorithm::WinogradLine,
            &x,
            &w,
            kept.as_deref(),
            None,
            &shape,
        );
        let b = conv2d_with(Algorithm::Im2col, &x, &w, None, None, &shape);
        println!(
            "384->{c_out} {kernel:?}: F(4, 5) {:.2} ms, im2col {:.2} ms (medians of {repeats}, \
             interleaved); max |diff| / max |out| {:.1e}",
            median(line),
            median(im2col),
            relative_diff(&a, &b)
        );
    }
}
