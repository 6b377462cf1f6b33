//! Times the F(4x4, 3x3) convolutions of the motion translator (`slr bench`'s W = 256) and of
//! VGG19 and LPIPS at their sizes, kernels kept as inference keeps them, against im2col's
//! result: `cargo run -p kernels --release --example f4_layers -- [REPEATS]`. Compare two
//! builds by running them in turn (A B B A): this machine's noise is larger than most changes.
mod common;

use common::{median_ms, relative_diff};
use kernels::ConvShape;
use kernels::dispatch::{Algorithm, conv2d_with, kept_algorithm, transformed_kernel};

fn main() {
    let repeats = common::repeats(21);
    for (name, c_in, c_out, s) in [
        ("translator dconv5", 512, 128, 32),
        ("translator dconv6", 256, 64, 64),
        ("translator dconv7", 128, 32, 128),
        ("translator dconv8", 64, 2, 256),
        ("enc spade 0 gamma+beta", 128, 128, 64),
        ("dec spade 4 gamma+beta", 128, 256, 32),
        ("dec spade 6 gamma+beta", 128, 64, 128),
        ("vgg19 64 -> 64", 64, 64, 256),
        ("vgg19 128 -> 128", 128, 128, 128),
        ("vgg19 256 -> 256", 256, 256, 64),
        ("vgg19 512 -> 512", 512, 512, 32),
        ("64 -> 64 at 384", 64, 64, 384),
    ] {
        let shape = ConvShape {
            input: [1, c_in, s, s],
            c_out,
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1, 1],
            dilation: [1, 1],
        };
        let x: Vec<f32> = (0..c_in * s * s).map(|i| (i % 97) as f32 * 0.01).collect();
        let w: Vec<f32> = (0..c_out * c_in * 9)
            .map(|i| (i % 83) as f32 * 0.001)
            .collect();
        let algorithm = kept_algorithm(&shape);
        let kept = transformed_kernel(&w, &shape, algorithm);
        let run = || conv2d_with(algorithm, &x, &w, kept.as_deref(), None, &shape);
        let ms = median_ms(repeats, || {
            std::hint::black_box(run());
        });
        let im2col = conv2d_with(Algorithm::Im2col, &x, &w, None, None, &shape);
        println!(
            "{name:<24} {c_in:>3} -> {c_out:<3} at {s:>3}^2 {algorithm:?}: {:6.2} ms (median of \
             {repeats}); max |diff| / max |out| against im2col {:.1e}",
            ms,
            relative_diff(&run(), &im2col)
        );
    }
}
