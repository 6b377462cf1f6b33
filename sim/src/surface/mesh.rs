//! `SurfaceMesh`: the fluid surface as a triangle mesh in camera space.
//!
//! Vertices sit on the pixel grid at a stride inside the fluid region, plus points along the
//! region's boundary (marching-squares loops snapped to the centres of the outermost fluid
//! pixels, so every vertex has a measured depth, and resampled at the stride). The boundary segments are
//! constraints of a constrained Delaunay triangulation (spade); triangles whose centroid falls
//! outside the region are dropped. Each vertex is lifted to 3D with the depth map and the
//! [`Camera`]. Boundary edges are classified as solid (an obstacle lies beyond them: `u.n = 0`)
//! or open (air or the frame border beyond: pressure 0, fluid enters or leaves).

use std::collections::{HashMap, VecDeque};

use glam::{DVec2, DVec3};
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

use super::contour::{boundary_loops, resample_loop, snap_inside};
use crate::{Camera, DepthMap, Error, FluidRegion, Result};

/// No face / no neighbour.
pub const NONE: u32 = u32::MAX;

/// The role of a mesh vertex in the pressure solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VertexKind {
    /// Inside the fluid: a free pressure unknown.
    Interior,
    /// On a solid boundary only: a free pressure unknown (natural `u.n = 0` condition).
    Solid,
    /// On an open boundary (air, frame border): pressure fixed at 0.
    Open,
}

/// The kind of a boundary edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeKind {
    /// Shared by two faces.
    Interior,
    /// An obstacle lies beyond it.
    Solid,
    /// Air or the frame border lies beyond it.
    Open,
}

/// A triangle mesh of the fluid surface.
#[derive(Clone, Debug)]
pub struct SurfaceMesh {
    /// Image position of each vertex, pixels.
    pub pixels: Vec<DVec2>,
    /// Camera-space position of each vertex (units of the depth map).
    pub positions: Vec<DVec3>,
    /// Triangles, counter-clockwise in the image (with y down: `cross(b - a, c - a) > 0`).
    pub triangles: Vec<[u32; 3]>,
    /// For each triangle, the neighbour across the edge opposite vertex k ([`NONE`] on the boundary).
    pub neighbours: Vec<[u32; 3]>,
    /// For each triangle, the kind of the edge opposite vertex k.
    pub edge_kinds: Vec<[EdgeKind; 3]>,
    /// The role of each vertex.
    pub vertex_kinds: Vec<VertexKind>,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// For each pixel of the fluid region and of the obstacles, the face that covers it or the
    /// nearest face (row-major; [`NONE`] elsewhere). This is the spatial index used to locate
    /// points on the mesh.
    pub face_of_pixel: Vec<u32>,
}

impl SurfaceMesh {
    /// Triangulates `region` with grid vertices every `stride` pixels and lifts it with `depth`
    /// (already validated: finite and positive on the fluid pixels) and `camera`.
    pub fn build(
        region: &FluidRegion,
        depth: &DepthMap,
        camera: &Camera,
        stride: usize,
    ) -> Result<Self> {
        let (w, h) = (region.width(), region.height());
        let stride = stride.max(1);
        let fluid = region.fluid();
        // Boundary vertices and constraint segments.
        let mut pixels: Vec<DVec2> = Vec::new();
        let mut constraints: Vec<[usize; 2]> = Vec::new();
        for lp in boundary_loops(fluid) {
            let pts = resample_loop(&snap_inside(&lp, fluid), stride as f64);
            if pts.len() < 3 {
                continue;
            }
            let base = pixels.len();
            pixels.extend_from_slice(&pts);
            for k in 0..pts.len() {
                constraints.push([base + k, base + (k + 1) % pts.len()]);
            }
        }
        // Grid vertices far enough from the boundary.
        let dist = distance_to_outside(fluid);
        // Boundary vertices sit on the centres of the outermost fluid pixels (distance 1).
        let min_dist = 1.0 + 0.5 * stride as f64;
        let offset = (stride - 1) / 2;
        for y in (offset..h).step_by(stride) {
            for x in (offset..w).step_by(stride) {
                if fluid.get(x, y) && dist[y * w + x] >= min_dist {
                    pixels.push(DVec2::new(x as f64, y as f64));
                }
            }
        }
        if pixels.len() < 3 {
            return Err(Error::Mesh(
                "the fluid region is too small to triangulate".into(),
            ));
        }
        let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
            ConstrainedDelaunayTriangulation::new();
        let mut handles = Vec::with_capacity(pixels.len());
        for p in &pixels {
            let hnd = cdt
                .insert(Point2::new(p.x, p.y))
                .map_err(|e| Error::Mesh(format!("inserting vertex ({}, {}): {e:?}", p.x, p.y)))?;
            handles.push(hnd);
        }
        let mut skipped = 0;
        for [a, b] in constraints {
            if handles[a] != handles[b] && cdt.try_add_constraint(handles[a], handles[b]).is_empty()
            {
                skipped += 1;
            }
        }
        if skipped > 0 {
            tracing::debug!(
                skipped,
                "boundary segments crossing other boundaries were left out"
            );
        }
        // Keep faces whose centroid pixel is fluid.
        let mut remap: HashMap<usize, u32> = HashMap::new();
        let mut out_pixels = Vec::new();
        let mut triangles = Vec::new();
        for face in cdt.inner_faces() {
            let vs = face.vertices();
            let p = vs.map(|v| DVec2::new(v.position().x, v.position().y));
            let c = (p[0] + p[1] + p[2]) / 3.0;
            let (cx, cy) = (c.x.round() as i64, c.y.round() as i64);
            if !fluid.get_signed(cx, cy) {
                continue;
            }
            let area2 = (p[1] - p[0]).perp_dot(p[2] - p[0]);
            if area2.abs() < 1e-9 {
                continue;
            }
            let mut tri = [0u32; 3];
            for k in 0..3 {
                let key = vs[k].fix().index();
                tri[k] = *remap.entry(key).or_insert_with(|| {
                    out_pixels.push(p[k]);
                    (out_pixels.len() - 1) as u32
                });
            }
            if area2 < 0.0 {
                tri.swap(1, 2);
            }
            triangles.push(tri);
        }
        if triangles.is_empty() {
            return Err(Error::Mesh(
                "no triangle lies inside the fluid region".into(),
            ));
        }
        let pixels = out_pixels;
        let positions = lift(&pixels, region, depth, camera);
        let neighbours = face_neighbours(&triangles);
        let edge_kinds = classify_edges(&pixels, &triangles, &neighbours, region);
        let mut vertex_kinds = vec![VertexKind::Interior; pixels.len()];
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let kind = edge_kinds[t][k];
                for v in [tri[(k + 1) % 3], tri[(k + 2) % 3]] {
                    let vk = &mut vertex_kinds[v as usize];
                    match kind {
                        EdgeKind::Open => *vk = VertexKind::Open,
                        EdgeKind::Solid if *vk == VertexKind::Interior => *vk = VertexKind::Solid,
                        _ => {}
                    }
                }
            }
        }
        let mut mesh = SurfaceMesh {
            pixels,
            positions,
            triangles,
            neighbours,
            edge_kinds,
            vertex_kinds,
            width: w,
            height: h,
            face_of_pixel: Vec::new(),
        };
        mesh.face_of_pixel = mesh.rasterise(region);
        Ok(mesh)
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn num_faces(&self) -> usize {
        self.triangles.len()
    }

    /// The three camera-space corners of face `f`.
    #[inline]
    pub fn corners(&self, f: usize) -> [DVec3; 3] {
        self.triangles[f].map(|v| self.positions[v as usize])
    }

    /// The face covering (or nearest to) pixel `(x, y)`, if the pixel is fluid or solid.
    #[inline]
    pub fn face_at_pixel(&self, x: i64, y: i64) -> Option<usize> {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return None;
        }
        let f = self.face_of_pixel[y as usize * self.width + x as usize];
        (f != NONE).then_some(f as usize)
    }

    /// Assigns each fluid and solid pixel the face whose image triangle contains its centre,
    /// then fills the pixels no triangle covers from their nearest covered neighbours (BFS).
    fn rasterise(&self, region: &FluidRegion) -> Vec<u32> {
        let (w, h) = (self.width, self.height);
        let mut map = vec![NONE; w * h];
        for (f, tri) in self.triangles.iter().enumerate() {
            let p = tri.map(|v| self.pixels[v as usize]);
            let (x0, x1) = (
                p.iter().map(|q| q.x).fold(f64::INFINITY, f64::min),
                p.iter().map(|q| q.x).fold(f64::NEG_INFINITY, f64::max),
            );
            let (y0, y1) = (
                p.iter().map(|q| q.y).fold(f64::INFINITY, f64::min),
                p.iter().map(|q| q.y).fold(f64::NEG_INFINITY, f64::max),
            );
            let area2 = (p[1] - p[0]).perp_dot(p[2] - p[0]);
            let (xs, xe) = (
                (x0.ceil() as i64).max(0),
                (x1.floor() as i64).min(w as i64 - 1),
            );
            let (ys, ye) = (
                (y0.ceil() as i64).max(0),
                (y1.floor() as i64).min(h as i64 - 1),
            );
            for y in ys..=ye {
                for x in xs..=xe {
                    let q = DVec2::new(x as f64, y as f64);
                    let l0 = (p[1] - q).perp_dot(p[2] - q) / area2;
                    let l1 = (p[2] - q).perp_dot(p[0] - q) / area2;
                    let l2 = 1.0 - l0 - l1;
                    if l0 >= -1e-9 && l1 >= -1e-9 && l2 >= -1e-9 {
                        map[y as usize * w + x as usize] = f as u32;
                    }
                }
            }
        }
        let wanted = |i: usize| region.fluid().as_slice()[i] || region.solid().as_slice()[i];
        let mut queue: VecDeque<usize> = (0..w * h).filter(|&i| map[i] != NONE).collect();
        while let Some(i) = queue.pop_front() {
            let (x, y) = (i % w, i / w);
            let nbs = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ];
            for k in nbs.into_iter().flatten() {
                if map[k] == NONE && wanted(k) {
                    map[k] = map[i];
                    queue.push_back(k);
                }
            }
        }
        for (i, m) in map.iter_mut().enumerate() {
            if !wanted(i) {
                *m = NONE;
            }
        }
        map
    }
}

/// Chamfer distance (weights 1 and sqrt 2) from each pixel to the nearest pixel outside `mask`
/// (the frame border counts as outside), pixels.
fn distance_to_outside(mask: &crate::Mask) -> Vec<f64> {
    let (w, h) = (mask.width(), mask.height());
    let big = (w + h) as f64 * 2.0;
    let mut d: Vec<f64> = mask
        .as_slice()
        .iter()
        .map(|&m| if m { big } else { 0.0 })
        .collect();
    let s2 = std::f64::consts::SQRT_2;
    let at = |d: &[f64], x: i64, y: i64| {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            0.0
        } else {
            d[y as usize * w + x as usize]
        }
    };
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let i = y as usize * w + x as usize;
            if d[i] > 0.0 {
                let m = (at(&d, x - 1, y) + 1.0)
                    .min(at(&d, x, y - 1) + 1.0)
                    .min(at(&d, x - 1, y - 1) + s2)
                    .min(at(&d, x + 1, y - 1) + s2);
                d[i] = d[i].min(m);
            }
        }
    }
    for y in (0..h as i64).rev() {
        for x in (0..w as i64).rev() {
            let i = y as usize * w + x as usize;
            if d[i] > 0.0 {
                let m = (at(&d, x + 1, y) + 1.0)
                    .min(at(&d, x, y + 1) + 1.0)
                    .min(at(&d, x + 1, y + 1) + s2)
                    .min(at(&d, x - 1, y + 1) + s2);
                d[i] = d[i].min(m);
            }
        }
    }
    d
}

/// Lifts image points to camera space with the depth of the nearby fluid pixels.
fn lift(pixels: &[DVec2], region: &FluidRegion, depth: &DepthMap, camera: &Camera) -> Vec<DVec3> {
    let (w, h) = (region.width(), region.height());
    let valid = region.fluid().as_slice();
    pixels
        .iter()
        .map(|p| {
            let z = crate::resample::sample_masked(depth.as_slice(), valid, w, h, p.x, p.y)
                .or_else(|| nearest_valid_depth(depth, valid, w, h, *p))
                .unwrap_or(1.0);
            camera.unproject(*p, z)
        })
        .collect()
}

fn nearest_valid_depth(
    depth: &DepthMap,
    valid: &[bool],
    w: usize,
    h: usize,
    p: DVec2,
) -> Option<f64> {
    let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
    for r in 1..8i64 {
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (cx + dx, cy + dy);
                if x >= 0
                    && y >= 0
                    && (x as usize) < w
                    && (y as usize) < h
                    && valid[y as usize * w + x as usize]
                {
                    return Some(depth.get(x as usize, y as usize) as f64);
                }
            }
        }
    }
    None
}

/// Neighbour of each triangle across the edge opposite each of its corners.
fn face_neighbours(triangles: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut edges: HashMap<(u32, u32), (u32, usize)> = HashMap::with_capacity(triangles.len() * 3);
    let mut out = vec![[NONE; 3]; triangles.len()];
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[(k + 1) % 3], tri[(k + 2) % 3]);
            let key = (a.min(b), a.max(b));
            if let Some((other, ok)) = edges.remove(&key) {
                out[t][k] = other;
                out[other as usize][ok] = t as u32;
            } else {
                edges.insert(key, (t as u32, k));
            }
        }
    }
    out
}

/// Classifies each boundary edge by what lies beyond it: march outward from its midpoint along
/// the image normal until leaving the fluid; an obstacle pixel makes it solid, anything else open.
fn classify_edges(
    pixels: &[DVec2],
    triangles: &[[u32; 3]],
    neighbours: &[[u32; 3]],
    region: &FluidRegion,
) -> Vec<[EdgeKind; 3]> {
    triangles
        .iter()
        .zip(neighbours)
        .map(|(tri, nb)| {
            let mut kinds = [EdgeKind::Interior; 3];
            for k in 0..3 {
                if nb[k] != NONE {
                    continue;
                }
                let (a, b, c) = (
                    pixels[tri[(k + 1) % 3] as usize],
                    pixels[tri[(k + 2) % 3] as usize],
                    pixels[tri[k] as usize],
                );
                let mid = (a + b) / 2.0;
                let mut n = (b - a).perp().normalize_or_zero();
                if n.dot(mid - c) < 0.0 {
                    n = -n;
                }
                kinds[k] = EdgeKind::Open;
                for s in 1..=12 {
                    let q = mid + n * (0.5 * s as f64);
                    let (x, y) = (q.x.round() as i64, q.y.round() as i64);
                    if region.solid().get_signed(x, y) {
                        kinds[k] = EdgeKind::Solid;
                        break;
                    }
                    if !region.fluid().get_signed(x, y) {
                        break;
                    }
                }
            }
            kinds
        })
        .collect()
}
