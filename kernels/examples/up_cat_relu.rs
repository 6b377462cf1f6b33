//! Times the motion translator's fused decoder pass `relu(cat[up(a), up(b)])`
//! (`kernels::motion::up_cat_relu`) at its shapes for W = 256 and the plain bilinear x2
//! upsampling: `cargo run -p kernels --release --example up_cat_relu -- [REPEATS]`.
mod common;

use common::median_ms;
use kernels::motion::up_cat_relu;
use kernels::resample::bilinear_up2;

fn main() {
    let repeats = common::repeats(51);
    let mut total = 0.0;
    // (channels of each part, input size): the decoder's last four.
    for (c, s) in [(32, 128), (64, 64), (128, 32), (256, 16)] {
        let a: Vec<f32> = (0..c * s * s)
            .map(|i| (i % 97) as f32 * 0.01 - 0.4)
            .collect();
        let b: Vec<f32> = (0..c * s * s)
            .map(|i| (i % 89) as f32 * 0.01 - 0.4)
            .collect();
        let m = median_ms(repeats, || {
            std::hint::black_box(up_cat_relu(&[(&a, c), (&b, c)], [1, s, s]));
        });
        total += m;
        let u = median_ms(repeats, || {
            std::hint::black_box(bilinear_up2(&a, [1, c, s, s]));
        });
        println!(
            "2 x {c} channels at {s}: up_cat_relu {m:.3} ms, bilinear_up2 of one part {u:.3} ms"
        );
    }
    println!("up_cat_relu, the four: {total:.3} ms");
}
