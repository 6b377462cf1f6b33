//! Times the motion translator's fused decoder pass `relu(cat[up(a), up(b)])`
//! (`kernels::motion::up_cat_relu`) at its shapes for W = 256 and the plain bilinear x2
//! upsampling: `cargo run -p kernels --release --example up_cat_relu -- [REPEATS]`.
use std::time::Instant;

use kernels::motion::up_cat_relu;
use kernels::resample::bilinear_up2;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(51);
    let mut total = 0.0;
    // (channels of each part, input size): the decoder's last four.
    for (c, s) in [(32, 128), (64, 64), (128, 32), (256, 16)] {
        let a: Vec<f32> = (0..c * s * s)
            .map(|i| (i % 97) as f32 * 0.01 - 0.4)
            .collect();
        let b: Vec<f32> = (0..c * s * s)
            .map(|i| (i % 89) as f32 * 0.01 - 0.4)
            .collect();
        let t: Vec<f64> = (0..repeats)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(up_cat_relu(&[(&a, c), (&b, c)], [1, s, s]));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        let m = median(t);
        total += m;
        let u: Vec<f64> = (0..repeats)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(bilinear_up2(&a, [1, c, s, s]));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        println!(
            "2 x {c} channels at {s}: up_cat_relu {m:.3} ms, bilinear_up2 of one part {:.3} ms",
            median(u)
        );
    }
    println!("up_cat_relu, the four: {total:.3} ms");
}
