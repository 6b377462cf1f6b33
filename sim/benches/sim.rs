//! Benchmarks of the motion pipeline: densifying hints, the 2D grid simulation and the surface
//! simulation (60 steps each, mesh and factorisation included), on full-frame masks at 256x256
//! and 768x768 and on the bundled example (1024x768, with its obstacles).
//!
//! Targets on a 2-core machine: `sim_surface/full_256x256` under 0.5 s, `full_768x768` under 5 s.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use sim::{
    DepthMap, FluidRegion, Hint, Hints, Mask, MotionField, SimOptions, SurfaceOptions, simulate_2d,
    simulate_surface,
};

struct Case {
    name: String,
    region: FluidRegion,
    hints: Hints,
    depth: DepthMap,
}

fn full_frame(size: usize) -> Case {
    let mask = Mask::filled(size, size, true);
    let s = size as f32;
    let hints = Hints {
        hints: vec![
            Hint {
                x: 0.2 * s,
                y: 0.3 * s,
                u: 1.0,
                v: 0.3,
            },
            Hint {
                x: 0.7 * s,
                y: 0.6 * s,
                u: 0.6,
                v: -0.4,
            },
            Hint {
                x: 0.4 * s,
                y: 0.9 * s,
                u: 1.2,
                v: 0.1,
            },
        ],
        sigma: None,
    };
    let region = FluidRegion::new(&mask, None).unwrap();
    let depth = DepthMap::ground_plane(&mask, &sim::Camera::for_image(size, size));
    Case {
        name: format!("full_{size}x{size}"),
        region,
        hints,
        depth,
    }
}

fn example() -> Option<Case> {
    let dir = data::repo_root().join("examples");
    let mask = Mask::load(&dir.join("chenonceau_mask.png")).ok()?;
    let obstacles = Mask::load(&dir.join("chenonceau_obstacles.png")).ok()?;
    let hints = Hints::load(&dir.join("chenonceau_hints.json")).ok()?;
    let region = FluidRegion::new(&mask, Some(&obstacles)).ok()?;
    let depth = DepthMap::ground_plane(&mask, &sim::Camera::for_image(mask.width(), mask.height()));
    Some(Case {
        name: "example_1024x768".into(),
        region,
        hints,
        depth,
    })
}

fn cases() -> Vec<Case> {
    let mut v = vec![full_frame(256), full_frame(768)];
    v.extend(example());
    v
}

fn initial(case: &Case) -> MotionField {
    case.hints.densify(case.region.fluid())
}

fn bench(c: &mut Criterion) {
    let opts = SimOptions {
        steps: 60,
        ..SimOptions::default()
    };
    let cases = cases();
    let mut g = c.benchmark_group("sim_dense");
    for case in &cases {
        g.bench_function(&case.name, |b| {
            b.iter(|| black_box(case.hints.densify(case.region.fluid())))
        });
    }
    g.finish();

    let mut g = c.benchmark_group("sim_surface");
    g.sample_size(10);
    for case in &cases {
        let init = initial(case);
        let so = SurfaceOptions {
            sim: opts.clone(),
            stride: None,
        };
        g.bench_function(&case.name, |b| {
            b.iter(|| {
                black_box(
                    simulate_surface(&init, &case.region, &case.depth, &so, &mut |_| {}).unwrap(),
                )
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("sim_2d");
    g.sample_size(10);
    for case in &cases {
        let init = initial(case);
        g.bench_function(&case.name, |b| {
            b.iter(|| black_box(simulate_2d(&init, &case.region, &opts, &mut |_| {}).unwrap()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
