//! Differential operators on the surface mesh: piecewise-linear (P1) finite elements.
//!
//! Pressure lives on vertices, velocity is constant per face and tangent to it. With the hat
//! function `phi_i` of vertex i, on face f: `grad phi_i = n_f x e_i / (2 A_f)` (`e_i` the edge
//! opposite i, counter-clockwise). Then
//! - gradient of pressure on face f: `sum_i p_i grad phi_i` (the appendix's per-face `grad p`);
//! - weak divergence at vertex i: `D_i(u) = sum_f A_f grad phi_i . u_f`;
//! - the Laplace-Beltrami (stiffness) matrix `L_ij = sum_f A_f grad phi_i . grad phi_j`, which is
//!   the cotangent formula `L_ij = -(cot a_ij + cot b_ij) / 2`, `L_ii = -sum_j L_ij`.
//!
//! Projection: `L p = D(u)` on the free vertices (p = 0 on open-boundary vertices, natural
//! `u.n = 0` on solid ones), then `u -= kappa * grad p`. With kappa = 1 the result is
//! weakly divergence-free: `D_i(u*) = 0` at every free vertex.

use glam::DVec3;

use super::mesh::{SurfaceMesh, VertexKind};
use crate::{Result, SpdSolver};

/// Geometry of one face in camera space.
#[derive(Clone, Copy, Debug)]
pub struct FaceGeometry {
    /// Area (units of the depth map, squared).
    pub area: f64,
    /// Unit normal.
    pub normal: DVec3,
    /// Gradients of the three hat functions.
    pub grads: [DVec3; 3],
    /// Centroid.
    pub centroid: DVec3,
}

/// The geometry of every face.
pub fn face_geometry(mesh: &SurfaceMesh) -> Vec<FaceGeometry> {
    (0..mesh.num_faces())
        .map(|f| {
            let [a, b, c] = mesh.corners(f);
            let cross = (b - a).cross(c - a);
            let area2 = cross.length().max(1e-300);
            let n = cross / area2;
            let grads = [
                n.cross(c - b) / area2,
                n.cross(a - c) / area2,
                n.cross(b - a) / area2,
            ];
            FaceGeometry {
                area: 0.5 * area2,
                normal: n,
                grads,
                centroid: (a + b + c) / 3.0,
            }
        })
        .collect()
}

/// The cotangent Laplace-Beltrami matrix of the whole mesh as merged, sorted entries
/// `(row, col, value)` (both triangles of the symmetric matrix).
pub fn cotan_laplacian(mesh: &SurfaceMesh) -> Vec<(usize, usize, f64)> {
    let mut entries = Vec::with_capacity(mesh.num_faces() * 9);
    for (f, tri) in mesh.triangles.iter().enumerate() {
        let p = mesh.corners(f);
        for k in 0..3 {
            // The angle at corner k is opposite the edge (k+1, k+2).
            let (i, j) = (tri[(k + 1) % 3] as usize, tri[(k + 2) % 3] as usize);
            let (u, v) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
            let cot = u.dot(v) / u.cross(v).length().max(1e-300);
            let wgt = 0.5 * cot;
            entries.push((i, j, -wgt));
            entries.push((j, i, -wgt));
            entries.push((i, i, wgt));
            entries.push((j, j, wgt));
        }
    }
    merge(entries)
}

fn merge(mut entries: Vec<(usize, usize, f64)>) -> Vec<(usize, usize, f64)> {
    entries.sort_unstable_by_key(|e| (e.0, e.1));
    let mut out: Vec<(usize, usize, f64)> = Vec::with_capacity(entries.len() / 2);
    for e in entries {
        match out.last_mut() {
            Some(last) if last.0 == e.0 && last.1 == e.1 => last.2 += e.2,
            _ => out.push(e),
        }
    }
    out
}

/// The pressure projection of a mesh: the factorised Laplacian on the free vertices.
pub struct Projection {
    geometry: Vec<FaceGeometry>,
    /// Unknown index of each vertex (`usize::MAX` for fixed-pressure vertices).
    unknown: Vec<usize>,
    solver: SpdSolver,
    kappa: f64,
}

impl Projection {
    /// Assembles and factorises the Laplacian once for `mesh`. A connected part of the mesh
    /// with no open vertex (enclosed by solids) gets one vertex pinned at pressure 0.
    pub fn new(mesh: &SurfaceMesh, kappa: f64) -> Result<Self> {
        let nv = mesh.num_vertices();
        let mut pinned: Vec<bool> = mesh
            .vertex_kinds
            .iter()
            .map(|k| *k == VertexKind::Open)
            .collect();
        // Components (through shared vertices) without an open vertex.
        let mut parent: Vec<usize> = (0..nv).collect();
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for tri in &mesh.triangles {
            for k in 1..3 {
                let (a, b) = (
                    find(&mut parent, tri[0] as usize),
                    find(&mut parent, tri[k] as usize),
                );
                parent[a] = b;
            }
        }
        let mut open_root = vec![false; nv];
        for (v, _) in pinned.iter().enumerate().filter(|(_, p)| **p) {
            let r = find(&mut parent, v);
            open_root[r] = true;
        }
        for (v, pin) in pinned.iter_mut().enumerate() {
            let r = find(&mut parent, v);
            if !open_root[r] {
                *pin = true;
                open_root[r] = true;
            }
        }
        let mut unknown = vec![usize::MAX; nv];
        let mut n = 0;
        for v in 0..nv {
            if !pinned[v] {
                unknown[v] = n;
                n += 1;
            }
        }
        let lower: Vec<(usize, usize, f64)> = cotan_laplacian(mesh)
            .into_iter()
            .filter_map(|(i, j, v)| {
                let (r, c) = (unknown[i], unknown[j]);
                (r != usize::MAX && c != usize::MAX && r >= c).then_some((r, c, v))
            })
            .collect();
        let solver = SpdSolver::new(n, &lower)?;
        Ok(Self {
            geometry: face_geometry(mesh),
            unknown,
            solver,
            kappa,
        })
    }

    /// The face geometry the projection uses.
    pub fn geometry(&self) -> &[FaceGeometry] {
        &self.geometry
    }

    /// Weak divergence `D_i(u)` at every vertex for face velocities `vel`.
    pub fn divergence(&self, mesh: &SurfaceMesh, vel: &[DVec3]) -> Vec<f64> {
        let mut div = vec![0.0; mesh.num_vertices()];
        for (f, tri) in mesh.triangles.iter().enumerate() {
            let g = &self.geometry[f];
            for k in 0..3 {
                div[tri[k] as usize] += g.area * g.grads[k].dot(vel[f]);
            }
        }
        div
    }

    /// Whether vertex `v` carries a pressure unknown (not on an open boundary).
    pub fn is_free(&self, v: usize) -> bool {
        self.unknown[v] != usize::MAX
    }

    /// Projects the face velocities in place: `u -= kappa * grad p` with `L p = D(u)`.
    pub fn project(&self, mesh: &SurfaceMesh, vel: &mut [DVec3]) {
        let div = self.divergence(mesh, vel);
        let mut p = vec![0.0; self.solver.len()];
        for (v, &k) in self.unknown.iter().enumerate() {
            if k != usize::MAX {
                p[k] = div[v];
            }
        }
        self.solver.solve_in_place(&mut p);
        let pv = |v: u32| {
            let k = self.unknown[v as usize];
            if k == usize::MAX { 0.0 } else { p[k] }
        };
        for (f, tri) in mesh.triangles.iter().enumerate() {
            let g = &self.geometry[f];
            let grad = g.grads[0] * pv(tri[0]) + g.grads[1] * pv(tri[1]) + g.grads[2] * pv(tri[2]);
            vel[f] -= grad * self.kappa;
        }
    }
}
