//! Training samples per second at W = 256 from the Holynski sample, 2 worker threads
//! (`cargo bench -p train --bench loader`). Each measured iteration loads one batch of 8 with
//! the official augmentation; samples/s = 8 / the reported time.

use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use data::{Dataset, DatasetKind, SampleOptions, Split};
use train::{Loader, LoaderOptions};

fn bench(c: &mut Criterion) {
    let root =
        data::shared_path("data/datasets/holynski_sample").expect("the shared sample datasets");
    let ds = Arc::new(Dataset::open(DatasetKind::Holynski, &root, Split::Train).unwrap());
    let device = burn::prelude::Device::flex();
    let batch = 8;
    let mut group = c.benchmark_group("loader");
    group
        .sample_size(10)
        .throughput(Throughput::Elements(batch as u64));
    let mut loader = Loader::new(
        ds,
        LoaderOptions {
            batch,
            workers: 2,
            prefetch: 2,
            seed: 0,
            epoch: 0,
            batches: None,
            first_batch: 0,
            balanced: false,
            sample: SampleOptions {
                size: 256,
                augment: true,
                hints: false,
            },
            cache_bytes: 1 << 30,
        },
        &device,
    );
    group.bench_function("holynski_w256_2workers_batch8", |b| {
        b.iter(|| loader.next().unwrap().unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
