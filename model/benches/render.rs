//! Benchmarks of the SLR test-mode forward on the CPU backend (flex), with the official
//! random-init checkpoint from `../shared/fixtures/official`: `encode` (the per-video part:
//! encoder, background, alpha encoder) and `render_frame` (the per-frame part: two splats, fluid
//! decoder, alpha refiner, composite) at W = 256 and W = 512.
//!
//! Official PyTorch on this kind of machine (2 threads): 4.4 s per frame at W = 256, 1.6 s per
//! video. Targets: per frame under 2.2 s, per video under 1.2 s.

use burn::prelude::*;
use criterion::{Criterion, criterion_group, criterion_main};
use model::{Checkpoint, Slr, tensor_from_vec};

fn bench(c: &mut Criterion) {
    let Some(official) = testkit::shared_for_test("fixtures/official") else {
        return;
    };
    let device = Device::flex();
    let ckpt = Checkpoint::open(&official.join("slr_v1_random_init.pth")).unwrap();
    let slr = Slr::load(&ckpt, &device).unwrap();
    let motion256 = sim::read_flow_npy(&official.join("parity/w256_motion.npy")).unwrap();
    let mut g = c.benchmark_group("slr");
    g.sample_size(10);
    for w in [256usize, 512] {
        let image: Vec<f32> = (0..3 * w * w)
            .map(|i| ((i * 7919) % 2001) as f32 / 1000.0 - 1.0)
            .collect();
        let image = tensor_from_vec(image, [1, 3, w, w], &device);
        let motion = if w == 256 {
            motion256.clone()
        } else {
            motion256.resize_bilinear(w, w)
        };
        let mut back = motion.clone();
        back.scale(-1.0, -1.0);
        let (t, n) = (17, 60);
        let field =
            |m: &sim::MotionField| tensor_from_vec(m.as_planar().to_vec(), [1, 2, w, w], &device);
        let fwd = field(&sim::euler_displacement(&motion, t));
        let bwd = field(&sim::euler_displacement(&back, n - t));
        if w == 256 {
            g.bench_function("encode_256", |b| {
                b.iter(|| slr.encode(image.clone()).unwrap().a0.into_data())
            });
        }
        let state = slr.encode(image.clone()).unwrap();
        g.bench_function(format!("render_frame_{w}"), |b| {
            b.iter(|| {
                slr.render(&state, fwd.clone(), bwd.clone(), t, n)
                    .image
                    .into_data()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
