//! Material points on the surface mesh, stepped through the pressure projection.

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use super::SurfaceOptions;
use super::mesh::{EdgeKind, NONE, SurfaceMesh};
use super::operators::{FaceGeometry, Projection};
use crate::{Camera, DepthMap, Error, FluidRegion, MotionField, Result};

/// Barycentric positions of the 4 material points seeded on a face.
const SEEDS: [[f64; 3]; 4] = [
    [2.0 / 3.0, 1.0 / 6.0, 1.0 / 6.0],
    [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0],
    [1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0],
    [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
];

/// A material point: position on the mesh, 3D velocity (units per frame), its face.
#[derive(Clone, Copy, Debug)]
struct Point {
    pos: DVec3,
    vel: DVec3,
    face: u32,
}

/// A surface simulation in progress: mesh, projection, face velocities and material points.
pub struct SurfaceSim {
    mesh: SurfaceMesh,
    camera: Camera,
    projection: Projection,
    /// Face velocities, camera space, units per frame.
    vel: Vec<DVec3>,
    initial: Vec<DVec3>,
    /// Faces where the initial flow enters through an open boundary edge.
    inflow: Vec<u32>,
    points: Vec<Point>,
    flip: f64,
}

impl SurfaceSim {
    /// Builds the mesh, factorises the projection and seeds the points from the 2D flow
    /// `initial` (pixels per frame). `depth` must be finite and positive on the fluid.
    pub fn new(
        initial: &MotionField,
        region: &FluidRegion,
        depth: &DepthMap,
        opts: &SurfaceOptions,
    ) -> Result<Self> {
        opts.sim.validate()?;
        let (w, h) = (region.width(), region.height());
        initial.check_size(w, h, "initial motion")?;
        initial.check_finite("initial motion")?;
        if depth.width() != w || depth.height() != h {
            return Err(Error::SizeMismatch {
                what: "depth".into(),
                got_w: depth.width(),
                got_h: depth.height(),
                want_w: w,
                want_h: h,
            });
        }
        depth.check_positive(region.fluid(), "depth")?;
        let camera = Camera::for_image(w, h);
        let mesh = SurfaceMesh::build(region, depth, &camera, opts.stride_for(w, h))?;
        let projection = Projection::new(&mesh, opts.sim.incompressibility as f64)?;
        tracing::debug!(
            vertices = mesh.num_vertices(),
            faces = mesh.num_faces(),
            "surface mesh"
        );
        let valid = region.fluid().as_slice();
        let vel: Vec<DVec3> = (0..mesh.num_faces())
            .into_par_iter()
            .map(|f| {
                face_velocity_from_flow(
                    &mesh,
                    &camera,
                    projection.geometry()[f].centroid,
                    f,
                    initial,
                    valid,
                )
            })
            .collect();
        let inflow = (0..mesh.num_faces() as u32)
            .filter(|&f| {
                let tri = mesh.triangles[f as usize];
                (0..3).any(|k| {
                    mesh.edge_kinds[f as usize][k] == EdgeKind::Open && {
                        let (a, b) = (
                            mesh.positions[tri[(k + 1) % 3] as usize],
                            mesh.positions[tri[(k + 2) % 3] as usize],
                        );
                        let c = mesh.positions[tri[k] as usize];
                        // Outward in-plane normal of the edge.
                        let n = projection.geometry()[f as usize].normal.cross(b - a);
                        let n = if n.dot((a + b) * 0.5 - c) < 0.0 {
                            -n
                        } else {
                            n
                        };
                        vel[f as usize].dot(n) < 0.0
                    }
                })
            })
            .collect();
        let mut sim = SurfaceSim {
            mesh,
            camera,
            projection,
            initial: vel.clone(),
            vel,
            inflow,
            points: Vec::new(),
            flip: opts.sim.flip as f64,
        };
        sim.projection.project(&sim.mesh, &mut sim.vel);
        for f in 0..sim.mesh.num_faces() {
            let v = sim.vel[f];
            sim.seed(f, SEEDS.len(), v);
        }
        Ok(sim)
    }

    /// The mesh.
    pub fn mesh(&self) -> &SurfaceMesh {
        &self.mesh
    }

    /// The pressure projection.
    pub fn projection(&self) -> &Projection {
        &self.projection
    }

    /// Face velocities, camera space, units per frame.
    pub fn face_velocities(&self) -> &[DVec3] {
        &self.vel
    }

    /// Number of material points.
    pub fn num_points(&self) -> usize {
        self.points.len()
    }

    fn seed(&mut self, f: usize, count: usize, vel: DVec3) {
        let [a, b, c] = self.mesh.corners(f);
        for s in SEEDS.iter().take(count) {
            self.points.push(Point {
                pos: a * s[0] + b * s[1] + c * s[2],
                vel,
                face: f as u32,
            });
        }
    }

    /// One time step of one frame.
    pub fn step(&mut self) {
        // Advect and re-project onto the mesh; drop points that leave through open boundaries.
        let (mesh, camera) = (&self.mesh, &self.camera);
        let geometry = self.projection.geometry();
        self.points.par_iter_mut().for_each(|p| {
            let moved = p.pos + p.vel;
            match locate(mesh, geometry, camera, moved, p.face as usize) {
                Some((face, pos)) => {
                    if face != p.face as usize {
                        let n = geometry[face].normal;
                        let speed = p.vel.length();
                        let t = p.vel - n * n.dot(p.vel);
                        p.vel = t.normalize_or_zero() * speed;
                    }
                    p.pos = pos;
                    p.face = face as u32;
                }
                None => p.face = NONE,
            }
        });
        self.points.retain(|p| p.face != NONE);
        // Sources at inflow faces.
        let mut count = vec![0u32; self.mesh.num_faces()];
        for p in &self.points {
            count[p.face as usize] += 1;
        }
        for k in 0..self.inflow.len() {
            let f = self.inflow[k] as usize;
            let missing = SEEDS.len().saturating_sub(count[f] as usize);
            if missing > 0 {
                let v = self.initial[f];
                self.seed(f, missing, v);
            }
        }
        // Points to faces (faces without points keep their velocity), projection, faces to points.
        self.transfer_to_faces();
        let old = self.vel.clone();
        self.projection.project(&self.mesh, &mut self.vel);
        let (vel, flip) = (&self.vel, self.flip);
        self.points.par_iter_mut().for_each(|p| {
            let f = p.face as usize;
            p.vel = (p.vel + vel[f] - old[f]) * flip + vel[f] * (1.0 - flip);
        });
    }

    fn transfer_to_faces(&mut self) {
        let mut sum = vec![DVec3::ZERO; self.mesh.num_faces()];
        let mut count = vec![0u32; self.mesh.num_faces()];
        for p in &self.points {
            sum[p.face as usize] += p.vel;
            count[p.face as usize] += 1;
        }
        for f in 0..sum.len() {
            if count[f] > 0 {
                let n = self.projection.geometry()[f].normal;
                let v = sum[f] / count[f] as f64;
                self.vel[f] = v - n * n.dot(v);
            }
        }
    }

    /// The image-space flow (pixels per frame) at every fluid pixel of `region`, zero elsewhere:
    /// vertex velocities (area-weighted means of their faces) interpolated at the point of the
    /// surface seen through each pixel, then projected through the camera.
    pub fn image_flow(&self, region: &FluidRegion) -> MotionField {
        let mesh = &self.mesh;
        let geometry = self.projection.geometry();
        let mut vsum = vec![DVec3::ZERO; mesh.num_vertices()];
        let mut asum = vec![0.0; mesh.num_vertices()];
        for (f, tri) in mesh.triangles.iter().enumerate() {
            for &v in tri {
                vsum[v as usize] += self.vel[f] * geometry[f].area;
                asum[v as usize] += geometry[f].area;
            }
        }
        let vvel: Vec<DVec3> = vsum
            .iter()
            .zip(&asum)
            .map(|(s, a)| if *a > 0.0 { *s / *a } else { DVec3::ZERO })
            .collect();
        let (w, h) = (mesh.width, mesh.height);
        let fluid = region.fluid().as_slice();
        let rows: Vec<Vec<[f32; 2]>> = (0..h)
            .into_par_iter()
            .map(|y| {
                (0..w)
                    .map(|x| {
                        let i = y * w + x;
                        let f = mesh.face_of_pixel[i];
                        if !fluid[i] || f == NONE {
                            return [0.0, 0.0];
                        }
                        let f = f as usize;
                        let [a, b, c] = mesh.corners(f);
                        let ray = self.camera.ray(DVec2::new(x as f64, y as f64));
                        let n = geometry[f].normal;
                        let denom = n.dot(ray);
                        let q = if denom.abs() > 1e-12 {
                            ray * (n.dot(a) / denom)
                        } else {
                            geometry[f].centroid
                        };
                        let q = if q.z > 0.0 { q } else { geometry[f].centroid };
                        let l = barycentric(q, a, b, c);
                        let tri = mesh.triangles[f];
                        let v = vvel[tri[0] as usize] * l[0]
                            + vvel[tri[1] as usize] * l[1]
                            + vvel[tri[2] as usize] * l[2];
                        let uv = self.camera.project_velocity(q, v);
                        [uv.x as f32, uv.y as f32]
                    })
                    .collect()
            })
            .collect();
        let mut out = MotionField::zeros(w, h);
        for (y, row) in rows.into_iter().enumerate() {
            for (x, uv) in row.into_iter().enumerate() {
                out.set(x, y, uv);
            }
        }
        out
    }
}

/// The 3D velocity in face `f`'s plane whose image projection at the face's centroid equals the
/// 2D flow there (bilinear over fluid pixels). Zero for faces seen edge-on.
fn face_velocity_from_flow(
    mesh: &SurfaceMesh,
    camera: &Camera,
    centroid: DVec3,
    f: usize,
    flow: &MotionField,
    valid: &[bool],
) -> DVec3 {
    let [a, b, c] = mesh.corners(f);
    let (e1, e2) = (b - a, c - a);
    let px = camera.project(centroid);
    let (w, h) = (flow.width(), flow.height());
    let du = crate::resample::sample_masked(flow.u(), valid, w, h, px.x, px.y).unwrap_or(0.0);
    let dv = crate::resample::sample_masked(flow.v(), valid, w, h, px.x, px.y).unwrap_or(0.0);
    // J(c) e for both edges: the image velocity of moving along each edge.
    let j1 = camera.project_velocity(centroid, e1);
    let j2 = camera.project_velocity(centroid, e2);
    let det = j1.x * j2.y - j2.x * j1.y;
    let scale = j1.length() * j2.length();
    if det.abs() <= 1e-9 * scale.max(1e-300) {
        return DVec3::ZERO;
    }
    let mu = (du * j2.y - j2.x * dv) / det;
    let lambda = (j1.x * dv - du * j1.y) / det;
    e1 * mu + e2 * lambda
}

/// The point `q` projected onto the plane of face `f`, if it falls inside the face. The
/// barycentric coordinates are the hat functions, `1/3 + grad phi_i . (q - centroid)`.
#[inline]
fn inside(geometry: &[FaceGeometry], f: usize, q: DVec3) -> Option<DVec3> {
    const EPS: f64 = -1e-9;
    let g = &geometry[f];
    let d = q - g.centroid;
    let l = [g.grads[0].dot(d), g.grads[1].dot(d), g.grads[2].dot(d)].map(|x| x + 1.0 / 3.0);
    (l[0] >= EPS && l[1] >= EPS && l[2] >= EPS).then(|| q - g.normal * g.normal.dot(d))
}

/// Locates a moved point on the mesh. Most points stay in their face (`from`) or move to a
/// neighbour; otherwise the face covering the point's pixel (the mesh's spatial index) and its
/// neighbours are tried, and the nearest point among them is taken. `None` when the point has
/// left the surface through an open boundary (its pixel is air or outside the frame).
fn locate(
    mesh: &SurfaceMesh,
    geometry: &[FaceGeometry],
    camera: &Camera,
    q: DVec3,
    from: usize,
) -> Option<(usize, DVec3)> {
    if q.z <= 0.0 || !q.is_finite() {
        return None;
    }
    let near = |f: usize| {
        std::iter::once(f as u32).chain(mesh.neighbours[f].iter().copied().filter(|&n| n != NONE))
    };
    for f in near(from) {
        if let Some(p) = inside(geometry, f as usize, q) {
            return Some((f as usize, p));
        }
    }
    let px = camera.project(q);
    // Nearest pixel; anything left of or above the frame is outside (no libm rounding call).
    if !(px.x >= -0.5 && px.y >= -0.5) {
        return None;
    }
    let f0 = mesh.face_at_pixel((px.x + 0.5) as i64, (px.y + 0.5) as i64)?;
    for f in near(f0) {
        if let Some(p) = inside(geometry, f as usize, q) {
            return Some((f as usize, p));
        }
    }
    // Off the mesh (on the rim of the region or past a solid boundary): the nearest point.
    let mut best: Option<(usize, DVec3, f64)> = None;
    for f in near(f0) {
        let cp = closest_point_on_triangle(q, mesh.corners(f as usize));
        let d = cp.distance_squared(q);
        if best.is_none_or(|b| d < b.2) {
            best = Some((f as usize, cp, d));
        }
    }
    best.map(|(f, p, _)| (f, p))
}

/// Barycentric coordinates of `q` (on the plane of the triangle) clamped to the triangle.
fn barycentric(q: DVec3, a: DVec3, b: DVec3, c: DVec3) -> [f64; 3] {
    let (v0, v1, v2) = (b - a, c - a, q - a);
    let (d00, d01, d11, d20, d21) = (v0.dot(v0), v0.dot(v1), v1.dot(v1), v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-300 {
        return [1.0 / 3.0; 3];
    }
    let l1 = ((d11 * d20 - d01 * d21) / den).max(0.0);
    let l2 = ((d00 * d21 - d01 * d20) / den).max(0.0);
    let l0 = (1.0 - l1 - l2).max(0.0);
    let s = l0 + l1 + l2;
    [l0 / s, l1 / s, l2 / s]
}

/// The point of triangle `t` nearest to `p` (Ericson, *Real-Time Collision Detection*, 5.1.5).
pub fn closest_point_on_triangle(p: DVec3, t: [DVec3; 3]) -> DVec3 {
    let [a, b, c] = t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let den = 1.0 / (va + vb + vc);
    a + ab * (vb * den) + ac * (vc * den)
}

/// Runs the surface simulation from `initial` (pixels per frame) on `region` with `depth` and
/// returns the image-space flow, zero outside the fluid. `on_step(k)` is called after each step.
pub fn simulate_surface(
    initial: &MotionField,
    region: &FluidRegion,
    depth: &DepthMap,
    opts: &SurfaceOptions,
    on_step: &mut dyn FnMut(usize),
) -> Result<MotionField> {
    let mut sim = SurfaceSim::new(initial, region, depth, opts)?;
    for k in 0..opts.sim.steps {
        sim.step();
        on_step(k + 1);
    }
    tracing::debug!(points = sim.num_points(), "surface simulation done");
    Ok(sim.image_flow(region))
}
