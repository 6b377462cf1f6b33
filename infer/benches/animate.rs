//! Seconds per frame of `slr animate` with the official architecture at W = 256 (the random-init
//! official checkpoint; weights do not change the cost): the time between consecutive frames of
//! `infer::animate`, i.e. Euler displacements, both splats, decoder, refiner, composite and the
//! conversion back to pixels. `cargo bench -p infer --bench animate`.

use std::time::{Duration, Instant};

use burn::prelude::*;
use criterion::{Criterion, criterion_group, criterion_main};
use infer::{AnimateOptions, Renderer, Still, animate};

fn bench(c: &mut Criterion) {
    let official = data::shared_path("fixtures/official").expect("the shared fixtures");
    let device = Device::flex();
    let ckpt = model::Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let renderer = Renderer::Network(model::Generator::load(&ckpt, &device).unwrap());
    let w = 256;
    let still = Still {
        width: w,
        height: w,
        rgb: (0..3 * w * w).map(|i| (i % 251) as f32 / 251.0).collect(),
        quantized: false,
    };
    let motion = sim::MotionField::from_fn(w, w, |x, y| {
        [0.5 + 0.001 * x as f32, 0.2 + 0.001 * y as f32]
    });
    let opts = AnimateOptions {
        size: Some(w),
        frames: 60,
        ..Default::default()
    };
    let mut group = c.benchmark_group("animate");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(60));
    group.bench_function("frame_w256", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let k = left.min(8) as usize;
                let mut last: Option<Instant> = None;
                animate(
                    &renderer,
                    &still,
                    &motion,
                    None,
                    &opts,
                    10..11 + k,
                    &device,
                    |_| {
                        let now = Instant::now();
                        if let Some(t) = last {
                            total += now - t;
                        }
                        last = Some(now);
                        Ok(())
                    },
                )
                .unwrap();
                left -= k as u64;
            }
            total
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
