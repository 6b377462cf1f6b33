//! The pinhole camera of the surface simulation.
//!
//! Camera space: x to the right, **y down** (like image rows), z forward (depth), units of the
//! depth map. The paper's appendix writes `y = -(v - c_y) / f_y * d` (y up); flipping y is a
//! rotation of the frame and changes nothing in image space.

use glam::{DVec2, DVec3};

/// A pinhole camera with square pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (pixel centres at integers).
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Camera {
    /// The paper's camera: a 90-degree vertical field of view, principal point at the centre.
    /// The image spans `[-0.5, H - 0.5]`, so `fy = (H / 2) / tan(45 deg) = H / 2`.
    pub fn for_image(width: usize, height: usize) -> Self {
        let fy = height as f64 / 2.0;
        Self {
            fx: fy,
            fy,
            cx: width as f64 / 2.0 - 0.5,
            cy: height as f64 / 2.0 - 0.5,
        }
    }

    /// The 3D point at pixel `p` and depth `z`.
    #[inline]
    pub fn unproject(&self, p: DVec2, z: f64) -> DVec3 {
        DVec3::new(
            (p.x - self.cx) / self.fx * z,
            (p.y - self.cy) / self.fy * z,
            z,
        )
    }

    /// The pixel of a 3D point (`z > 0`).
    #[inline]
    pub fn project(&self, q: DVec3) -> DVec2 {
        DVec2::new(self.fx * q.x / q.z + self.cx, self.fy * q.y / q.z + self.cy)
    }

    /// The image velocity (pixels per frame) of a 3D point `q` moving with 3D velocity `vel`
    /// (units per frame): `d/dt [fx x/z + cx, fy y/z + cy]` (the paper's projection constraint).
    #[inline]
    pub fn project_velocity(&self, q: DVec3, vel: DVec3) -> DVec2 {
        let iz = 1.0 / q.z;
        DVec2::new(
            self.fx * (vel.x * iz - q.x * vel.z * iz * iz),
            self.fy * (vel.y * iz - q.y * vel.z * iz * iz),
        )
    }

    /// The viewing ray direction through pixel `p` (not normalised; z = 1).
    #[inline]
    pub fn ray(&self, p: DVec2) -> DVec3 {
        DVec3::new((p.x - self.cx) / self.fx, (p.y - self.cy) / self.fy, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_inverts_unproject_and_velocity_matches_finite_difference() {
        let cam = Camera::for_image(320, 240);
        let p = DVec2::new(37.25, 190.5);
        let q = cam.unproject(p, 3.5);
        assert!((cam.project(q) - p).length() < 1e-12);
        let vel = DVec3::new(0.01, -0.02, 0.03);
        let h = 1e-6;
        let fd = (cam.project(q + vel * h) - cam.project(q - vel * h)) / (2.0 * h);
        assert!((fd - cam.project_velocity(q, vel)).length() < 1e-6);
    }
}
