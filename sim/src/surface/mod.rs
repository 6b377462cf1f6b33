//! The 2.5D surface-only fluid simulation (SFS) of the paper's appendix.
//!
//! 1. The fluid region is triangulated ([`SurfaceMesh`]) and lifted to camera space with a depth
//!    map (or the ground-plane prior, [`DepthMap::ground_plane`]) through a pinhole camera with a
//!    90-degree vertical field of view ([`Camera::for_image`]).
//! 2. Each face gets the 3D velocity `V = mu e1 + lambda e2` (in its plane, `e1, e2` its edges)
//!    whose projection `J(c) V` equals the 2D flow sampled at the face's projected centroid `c`
//!    (the appendix's projection + in-plane constraints: a 2x2 solve per face).
//! 3. Four material points per face carry the velocity. Each step (one frame) they move in 3D,
//!    are re-projected onto the nearest face (located through the pixel-to-face index of the
//!    mesh, never a scan of all faces), and are dropped when they leave through an open boundary;
//!    faces on the boundary where the initial flow enters are refilled (sources).
//! 4. Face velocity = mean of its points; pressure projection with the cotangent Laplace-Beltrami
//!    operator ([`operators`]), factorised once per mesh; points updated PIC/FLIP.
//! 5. The final face velocities are interpolated to the vertices and projected back to an
//!    image-space flow (pixels per frame) at every fluid pixel.
//!
//! Deviations from the appendix, on purpose: the divergence and gradient are the consistent P1
//! finite-element pair (the appendix's per-vertex sum of edge coefficients is not symmetric
//! with its gradient); points keep their speed when re-projected onto a face with another
//! orientation; the output is interpolated from vertex velocities (smooth) instead of constant
//! per face.

mod contour;
mod mesh;
pub mod operators;
mod simulation;

pub use mesh::{EdgeKind, NONE, SurfaceMesh, VertexKind};
pub use operators::{FaceGeometry, Projection, cotan_laplacian, face_geometry};
pub use simulation::{SurfaceSim, simulate_surface};

use crate::SimOptions;

/// Options of the surface simulation.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SurfaceOptions {
    /// Steps, incompressibility, PIC/FLIP blend, seed.
    pub sim: SimOptions,
    /// Spacing of the mesh's grid vertices in pixels; `None` picks
    /// `max(3, ceil(max(W, H) / 256))`: a vertex every 3 pixels up to 768 px, then at most
    /// 256 vertices across the image.
    pub stride: Option<usize>,
}

impl SurfaceOptions {
    /// The stride used for an image of `width x height`.
    pub fn stride_for(&self, width: usize, height: usize) -> usize {
        self.stride
            .unwrap_or_else(|| width.max(height).div_ceil(256).max(3))
            .max(1)
    }
}
