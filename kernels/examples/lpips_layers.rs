//! Times the LPIPS AlexNet's five convolutions (both images of a 384x512 pair as one batch) by
//! the dispatch, with and without the kernel kept from call to call, by im2col, and by each
//! Winograd form that computes them: `cargo run -p kernels --example lpips_layers` (with
//! `GLIBC_TUNABLES=glibc.malloc.mmap_max=0`, as the `slr` binary sets its allocator).

mod common;

use kernels::winograd::{f2, f2k5, f4};
use kernels::{ConvShape, dispatch, im2col};

fn values(n: usize, seed: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (((i * 7919 + seed * 104729) % 2003) as f32 / 1001.5) - 1.0)
        .collect()
}

/// Median milliseconds of 11 runs after a warm-up.
fn median(run: impl FnMut()) -> f64 {
    common::median_ms(11, run)
}

fn main() {
    // (C_in, C_out, H, W, k, stride, pad) of conv1..conv5 on a 384x512 pair.
    let layers = [
        (3, 64, 384, 512, 11, 4, 2),
        (64, 192, 47, 63, 5, 1, 2),
        (192, 384, 23, 31, 3, 1, 1),
        (384, 256, 23, 31, 3, 1, 1),
        (256, 256, 23, 31, 3, 1, 1),
    ];
    for (i, &(c_in, c_out, h, w, k, s, p)) in layers.iter().enumerate() {
        let shape = ConvShape {
            input: [2, c_in, h, w],
            c_out,
            kernel: [k, k],
            stride: [s, s],
            padding: [p, p],
            dilation: [1, 1],
        };
        let x = values(2 * c_in * h * w, 1);
        let wt = values(c_out * c_in * k * k, 2);
        let kept = dispatch::kept_algorithm(&shape);
        let u = dispatch::transformed_kernel(&wt, &shape, kept);
        let mut line = format!(
            "conv{} {c_in}->{c_out} {h}x{w} k{k}: dispatch {:?} {:.2} ms, kept {kept:?} {:.2} ms, \
             im2col {:.2} ms",
            i + 1,
            dispatch::algorithm(&shape),
            median(|| drop(dispatch::conv2d(&x, &wt, None, &shape))),
            median(|| drop(dispatch::conv2d_with(
                kept,
                &x,
                &wt,
                u.as_deref(),
                None,
                &shape
            ))),
            median(|| drop(im2col::conv2d(&x, &wt, None, &shape))),
        );
        // Each Winograd form with its kernel transform and without it.
        type Transform = fn(&[f32], usize, usize) -> Vec<f32>;
        type Forward = fn(&[f32], &[f32], Option<&[f32]>, &ConvShape) -> Vec<f32>;
        let mut form = |name: &str, transform: Transform, forward: Forward| {
            let u = transform(&wt, c_out, c_in);
            line += &format!(
                ", {name} {:.2} ms ({:.2} transformed)",
                median(|| drop(forward(&x, &transform(&wt, c_out, c_in), None, &shape))),
                median(|| drop(forward(&x, &u, None, &shape)))
            );
        };
        if f2::fits(&shape) {
            form("f2", f2::transform_kernels, f2::forward);
        }
        if f4::fits(&shape) {
            form("f4", f4::transform_kernels, f4::forward);
        }
        if f2k5::fits(&shape) {
            form("f2k5", f2k5::transform_kernels, f2k5::forward);
        }
        println!("{line}");
    }
}
