//! Physical invariants of the 2D grid and the surface simulations.
//!
//! Every expected value here comes from the continuous problem (a divergence-free field, a
//! potential flow around a disc, a uniform flow on a plane), not from a previous run; the
//! tolerances were chosen from the measured discretisation errors, which are printed.

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::surface::{SurfaceMesh, SurfaceSim, VertexKind, cotan_laplacian};
use sim::{
    Camera, DepthMap, FluidRegion, Grid2d, Grid2dSim, Mask, MotionField, SimOptions,
    SurfaceOptions, simulate_2d, simulate_surface,
};

fn random_field(w: usize, h: usize, seed: u64) -> MotionField {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    MotionField::from_fn(w, h, |_, _| {
        [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]
    })
}

fn disc(w: usize, h: usize, cx: f64, cy: f64, r: f64) -> Mask {
    Mask::from_fn(w, h, |x, y| (x as f64 - cx).hypot(y as f64 - cy) <= r)
}

fn opts(steps: usize, kappa: f32) -> SimOptions {
    SimOptions {
        steps,
        incompressibility: kappa,
        ..SimOptions::default()
    }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn full_projection_removes_the_interior_divergence_of_a_random_field() {
    let (w, h) = (64, 48);
    // A fluid region with air around it and a rock inside.
    let mask = Mask::from_fn(w, h, |x, y| (4..60).contains(&x) && (3..45).contains(&y));
    let region = FluidRegion::new(&mask, Some(&disc(w, h, 30.0, 20.0, 6.0))).unwrap();
    let mut grid = Grid2d::new(&random_field(w, h, 1), &region, 1.0).unwrap();
    let before = rms(&grid.divergence());
    grid.project();
    let after = rms(&grid.divergence());
    println!("rms divergence before {before:.3e}, after {after:.3e}");
    assert!(after * 10.0 < before, "before {before}, after {after}");
    assert!(after < 1e-9 * before.max(1.0));
    assert_eq!(grid.max_solid_normal_velocity(), 0.0);
}

#[test]
fn solid_faces_carry_no_normal_velocity_after_a_simulation() {
    let (w, h) = (80, 60);
    let region = FluidRegion::new(
        &Mask::filled(w, h, true),
        Some(&disc(w, h, 40.0, 30.0, 8.0)),
    )
    .unwrap();
    let initial = MotionField::from_fn(w, h, |_, _| [1.0, 0.2]);
    let mut sim = Grid2dSim::new(&initial, &region, &opts(0, 0.75)).unwrap();
    for _ in 0..20 {
        sim.step();
    }
    let mean = sim.grid().cell_velocity().mean_speed(Some(region.fluid())) as f64;
    let normal = sim.grid().max_solid_normal_velocity();
    println!("max normal velocity at solids {normal:.3e}, mean speed {mean:.3}");
    assert!(normal < 1e-3 * mean);
}

/// Speeds of the 2D and surface results around a disc in a uniform stream to the right.
fn disc_probe(flow: &MotionField, cx: usize, cy: usize, r: usize) -> (f32, f32, f32) {
    let speed = |x: usize, y: usize| {
        let [u, v] = flow.get(x, y);
        (u * u + v * v).sqrt()
    };
    let upstream = speed(cx - r - 1, cy);
    let sides = 0.5 * (speed(cx, cy - r - 2) + speed(cx, cy + r + 2));
    let free = speed(6, 6);
    (upstream, sides, free)
}

#[test]
fn flow_around_a_disc_stagnates_upstream_and_speeds_up_at_the_sides_2d() {
    let (w, h, r) = (160, 120, 14);
    let region = FluidRegion::new(
        &Mask::filled(w, h, true),
        Some(&disc(w, h, 80.0, 60.0, r as f64)),
    )
    .unwrap();
    let initial = MotionField::from_fn(w, h, |_, _| [1.0, 0.0]);
    let flow = simulate_2d(&initial, &region, &opts(30, 1.0), &mut |_| {}).unwrap();
    let (up, sides, free) = disc_probe(&flow, 80, 60, r);
    println!("2D: upstream {up:.3}, sides {sides:.3}, free stream {free:.3}");
    assert!(up < 0.2 * free, "upstream {up} vs free {free}");
    assert!(sides > 1.2 * free, "sides {sides} vs free {free}");
    assert!(flow.as_planar().iter().all(|v| v.is_finite()));
}

#[test]
fn flow_around_a_disc_stagnates_upstream_and_speeds_up_at_the_sides_surface() {
    let (w, h, r) = (160, 120, 14);
    let region = FluidRegion::new(
        &Mask::filled(w, h, true),
        Some(&disc(w, h, 80.0, 60.0, r as f64)),
    )
    .unwrap();
    let initial = MotionField::from_fn(w, h, |_, _| [1.0, 0.0]);
    let depth = DepthMap::from_fn(w, h, |_, _| 5.0);
    let o = SurfaceOptions {
        sim: opts(30, 1.0),
        stride: Some(2),
    };
    let flow = simulate_surface(&initial, &region, &depth, &o, &mut |_| {}).unwrap();
    let (up, sides, free) = disc_probe(&flow, 80, 60, r);
    println!("surface: upstream {up:.3}, sides {sides:.3}, free stream {free:.3}");
    assert!(up < 0.2 * free, "upstream {up} vs free {free}");
    assert!(sides > 1.2 * free, "sides {sides} vs free {free}");
    for (i, &s) in region.solid().as_slice().iter().enumerate() {
        if s {
            assert_eq!(flow.get(i % w, i / w), [0.0, 0.0]);
        }
    }
}

#[test]
fn fronto_parallel_surface_matches_the_2d_simulation() {
    let (w, h) = (128, 96);
    let mask = Mask::from_fn(w, h, |x, y| y > 8 && y < 88 && x > 2);
    let region = FluidRegion::new(&mask, Some(&disc(w, h, 60.0, 48.0, 10.0))).unwrap();
    let initial = MotionField::from_fn(w, h, |x, y| {
        [0.8 + 0.2 * (y as f32 / 96.0), 0.15 * (x as f32 / 128.0)]
    });
    let mut initial = initial;
    initial.restrict_to(region.fluid());
    let depth = DepthMap::from_fn(w, h, |_, _| 3.0);
    let o = SurfaceOptions {
        sim: opts(20, 1.0),
        stride: Some(2),
    };
    let a = simulate_2d(&initial, &region, &o.sim, &mut |_| {}).unwrap();
    let b = simulate_surface(&initial, &region, &depth, &o, &mut |_| {}).unwrap();
    let (mut diff, mut norm, mut n) = (0.0f64, 0.0f64, 0);
    for (i, &f) in region.fluid().as_slice().iter().enumerate() {
        if f {
            let (x, y) = (i % w, i / w);
            let (p, q) = (a.get(x, y), b.get(x, y));
            diff += ((p[0] - q[0]) as f64).hypot((p[1] - q[1]) as f64);
            norm += (p[0] as f64).hypot(p[1] as f64);
            n += 1;
        }
    }
    let rel = diff / norm;
    println!("mean |2D - surface| / mean |2D| = {rel:.4} over {n} pixels");
    assert!(rel < 0.05, "relative difference {rel}");
}

/// A horizontal ground plane 1 unit below a level camera, seen in the lower part of the image.
fn ground(w: usize, h: usize) -> (Mask, DepthMap, Camera) {
    let cam = Camera::for_image(w, h);
    let top = h / 2 + 6;
    let mask = Mask::from_fn(w, h, |_, y| y >= top);
    // y_cam = (v - cy) / fy * z = 1  =>  z = fy / (v - cy).
    let depth = DepthMap::from_fn(w, h, |_, y| (cam.fy / (y as f64 - cam.cy).max(0.5)) as f32);
    (mask, depth, cam)
}

#[test]
fn a_uniform_flow_on_a_tilted_plane_is_foreshortened_and_preserved() {
    let (w, h) = (160, 120);
    let (mask, depth, cam) = ground(w, h);
    // Uniform 3D flow on the plane: sideways and away from the camera.
    let vel = DVec3::new(0.012, 0.0, 0.01);
    let initial = MotionField::from_fn(w, h, |x, y| {
        if !mask.get(x, y) {
            return [0.0, 0.0];
        }
        let q = cam.unproject(glam::DVec2::new(x as f64, y as f64), depth.get(x, y) as f64);
        let uv = cam.project_velocity(q, vel);
        [uv.x as f32, uv.y as f32]
    });
    // Foreshortening: image speed grows towards the bottom (nearer the camera).
    let s = |y: usize| initial.get(80, y);
    assert!(s(115)[0] > 2.0 * s(70)[0], "{:?} vs {:?}", s(115), s(70));
    let region = FluidRegion::new(&mask, None).unwrap();
    let o = SurfaceOptions {
        sim: opts(30, 1.0),
        stride: Some(2),
    };
    let out = simulate_surface(&initial, &region, &depth, &o, &mut |_| {}).unwrap();
    let (mut diff, mut norm) = (0.0f64, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            if mask.get(x, y) {
                let (p, q) = (initial.get(x, y), out.get(x, y));
                diff += ((p[0] - q[0]) as f64).hypot((p[1] - q[1]) as f64);
                norm += (p[0] as f64).hypot(p[1] as f64);
            }
        }
    }
    let rel = diff / norm;
    println!(
        "uniform plane flow: relative change {rel:.4}; near {:?} far {:?}",
        out.get(80, 115),
        out.get(80, 70)
    );
    assert!(rel < 0.01, "relative change {rel}");
    assert!(out.get(80, 115)[0] > 2.0 * out.get(80, 70)[0]);
}

fn tilted_plane_mesh() -> SurfaceMesh {
    let (w, h) = (60, 50);
    let cam = Camera::for_image(w, h);
    // The plane n.q = d seen through each pixel's ray has depth z = d / (n . ray) (positive
    // over the whole image for this n).
    let n = DVec3::new(0.1, -0.3, 0.9).normalize();
    let d = 3.0;
    let depth = DepthMap::from_fn(w, h, |x, y| {
        (d / n.dot(cam.ray(glam::DVec2::new(x as f64, y as f64)))) as f32
    });
    let region = FluidRegion::new(
        &Mask::filled(w, h, true),
        Some(&disc(w, h, 30.0, 25.0, 5.0)),
    )
    .unwrap();
    let mut mesh = SurfaceMesh::build(&region, &depth, &cam, 3).unwrap();
    // Depth maps are f32; put the vertices on the plane exactly (f64) for a 1e-9 check.
    for (q, p) in mesh.positions.iter_mut().zip(&mesh.pixels) {
        let ray = cam.ray(*p);
        *q = ray * (d / n.dot(ray));
    }
    mesh
}

#[test]
fn cotangent_laplacian_is_symmetric_and_annihilates_linear_functions() {
    let mesh = tilted_plane_mesh();
    let entries = cotan_laplacian(&mesh);
    let nv = mesh.num_vertices();
    let mut map = std::collections::HashMap::new();
    for &(i, j, v) in &entries {
        map.insert((i, j), v);
    }
    let scale = entries
        .iter()
        .map(|e| e.2.abs())
        .fold(0.0, |m: f64, d| if d > m || d.is_nan() { d } else { m });
    for (&(i, j), &v) in &map {
        assert!(
            (v - map.get(&(j, i)).copied().unwrap_or(0.0)).abs() <= 1e-12 * scale,
            "L[{i},{j}]"
        );
    }
    let apply = |f: &dyn Fn(DVec3) -> f64| {
        let mut out = vec![0.0; nv];
        for &(i, j, v) in &entries {
            out[i] += v * f(mesh.positions[j]);
        }
        out
    };
    let constant = apply(&|_| 1.0);
    let lin_a = apply(&|p| 2.0 * p.x - 0.5 * p.y + 3.0 * p.z + 1.0);
    let lin_b = apply(&|p| p.y);
    let mut interior = 0;
    for v in 0..nv {
        assert!(
            constant[v].abs() <= 1e-9 * scale,
            "constant at {v}: {}",
            constant[v]
        );
        if mesh.vertex_kinds[v] == VertexKind::Interior && !on_boundary(&mesh, v) {
            interior += 1;
            let size = mesh.positions[v].length();
            assert!(
                lin_a[v].abs() <= 1e-9 * scale * size,
                "linear at {v}: {}",
                lin_a[v]
            );
            assert!(
                lin_b[v].abs() <= 1e-9 * scale * size,
                "linear at {v}: {}",
                lin_b[v]
            );
        }
    }
    assert!(interior > 100, "only {interior} interior vertices");
}

fn on_boundary(mesh: &SurfaceMesh, v: usize) -> bool {
    mesh.triangles.iter().enumerate().any(|(f, t)| {
        (0..3).any(|k| {
            mesh.neighbours[f][k] == sim::surface::NONE
                && (t[(k + 1) % 3] as usize == v || t[(k + 2) % 3] as usize == v)
        })
    })
}

#[test]
fn surface_projection_makes_the_flow_weakly_divergence_free() {
    let (w, h) = (96, 72);
    let (mask, depth, _) = ground(w, h);
    let region = FluidRegion::new(&mask, Some(&disc(w, h, 48.0, 58.0, 5.0))).unwrap();
    let sim = SurfaceSim::new(
        &random_field(w, h, 3),
        &region,
        &depth,
        &SurfaceOptions {
            sim: opts(0, 1.0),
            stride: Some(2),
        },
    )
    .unwrap();
    let div = sim
        .projection()
        .divergence(sim.mesh(), sim.face_velocities());
    let free: Vec<f64> = (0..div.len())
        .filter(|&v| sim.projection().is_free(v))
        .map(|v| div[v])
        .collect();
    let faces = sim.face_velocities();
    let scale = faces.iter().map(|v| v.length()).sum::<f64>() / faces.len() as f64;
    let worst = free
        .iter()
        .map(|d| d.abs())
        .fold(0.0, |m: f64, d| if d > m || d.is_nan() { d } else { m });
    println!("max weak divergence at free vertices {worst:.3e} (mean face speed {scale:.3e})");
    assert!(worst < 1e-9 * scale.max(1e-12) * 10.0);
}

#[test]
fn mesh_has_open_and_solid_boundaries_and_indexes_every_fluid_pixel() {
    let (w, h) = (80, 60);
    let mask = Mask::from_fn(w, h, |x, y| y > 10 && x > 3);
    let region = FluidRegion::new(&mask, Some(&disc(w, h, 40.0, 35.0, 7.0))).unwrap();
    let mesh = SurfaceMesh::build(
        &region,
        &DepthMap::from_fn(w, h, |_, _| 2.0),
        &Camera::for_image(w, h),
        3,
    )
    .unwrap();
    let kinds = |k: VertexKind| mesh.vertex_kinds.iter().filter(|&&v| v == k).count();
    assert!(
        kinds(VertexKind::Open) > 20
            && kinds(VertexKind::Solid) > 8
            && kinds(VertexKind::Interior) > 200
    );
    for y in 0..h {
        for x in 0..w {
            if region.fluid().get(x, y) {
                assert!(
                    mesh.face_at_pixel(x as i64, y as i64).is_some(),
                    "pixel ({x}, {y})"
                );
            }
        }
    }
    // Solid vertices lie on the rim of the disc.
    for (v, k) in mesh.vertex_kinds.iter().enumerate() {
        if *k == VertexKind::Solid {
            let r = (mesh.pixels[v] - glam::DVec2::new(40.0, 35.0)).length();
            assert!((6.0..=9.5).contains(&r), "solid vertex at radius {r}");
        }
    }
}
