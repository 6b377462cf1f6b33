//! The convolution kernels on the geometries the networks spend their time in: each algorithm
//! the dispatch may choose, forward and weight gradient (`cargo bench -p kernels`).

use criterion::{Criterion, criterion_group, criterion_main};
use kernels::winograd::{f2, f4};
use kernels::{ConvShape, conv_grad, im2col};

fn values(n: usize, seed: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (((i * 7919 + seed * 104729) % 2003) as f32 / 1001.5) - 1.0)
        .collect()
}

fn shape(c: usize, side: usize) -> ConvShape {
    ConvShape {
        input: [1, c, side, side],
        c_out: c,
        kernel: [3, 3],
        stride: [1, 1],
        padding: [1, 1],
        dilation: [1, 1],
    }
}

fn bench(c: &mut Criterion) {
    for (channels, side) in [(64, 128), (128, 64), (256, 32)] {
        let s = shape(channels, side);
        let x = values(channels * side * side, 1);
        let w = values(channels * channels * 9, 2);
        let g = values(channels * side * side, 3);
        let name = format!("{channels}x{side}x{side}");
        let mut group = c.benchmark_group(format!("conv3x3/{name}"));
        group.sample_size(10);
        group.bench_function("im2col", |b| b.iter(|| im2col::conv2d(&x, &w, None, &s)));
        group.bench_function("winograd_f2", |b| b.iter(|| f2::conv2d(&x, &w, None, &s)));
        group.bench_function("winograd_f4", |b| b.iter(|| f4::conv2d(&x, &w, None, &s)));
        group.bench_function("weight_grad_shifted", |b| {
            b.iter(|| conv_grad::shifted_weight_grad(&x, &g, &s, 1 << 19))
        });
        group.bench_function("weight_grad_f4", |b| b.iter(|| f4::weight_grad(&x, &g, &s)));
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
