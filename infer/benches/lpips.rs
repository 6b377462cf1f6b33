//! LPIPS throughput at 384x512 (one pair per iteration), with the shared LPIPS weights. The
//! reference PyTorch `lpips` takes 0.085 s per pair on this kind of machine (2 threads).

use burn::prelude::*;
use criterion::{Criterion, criterion_group, criterion_main};
use infer::MetricNet;

fn bench(c: &mut Criterion) {
    let Some(weights) = testkit::shared_for_test("weights/lpips_alex_v0.1.safetensors") else {
        return;
    };
    let device = Device::flex();
    let net = MetricNet::load(&weights, &device).unwrap();
    let img = |seed: usize| {
        let data: Vec<f32> = (0..3 * 384 * 512)
            .map(|i| ((i * 7919 + seed) % 1000) as f32 / 1000.0)
            .collect();
        model::tensor_from_vec(data, [1, 3, 384, 512], &device)
    };
    let (a, b) = (img(1), img(2));
    let mut g = c.benchmark_group("metrics");
    g.sample_size(20);
    g.bench_function("lpips_pair_384x512", |bench| {
        bench.iter(|| net.lpips(a.clone(), b.clone()).unwrap())
    });
    g.bench_function("all_metrics_pair_384x512", |bench| {
        bench.iter(|| net.evaluate(a.clone(), b.clone()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
