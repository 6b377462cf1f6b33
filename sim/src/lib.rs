//! Motion fields for slr, on the CPU and without neural networks.
//!
//! - [`MotionField`] (`[2, H, W]`, pixels per frame), [`Mask`], [`Hints`] and the paper's
//!   Gaussian-weighted densification of hints into an initial motion;
//! - [`EulerIntegrator`]: displacements over N frames exactly as the official code, incrementally;
//! - [`simulate_2d`]: the 2D grid fluid simulation on the image plane (PIC/FLIP, MAC grid);
//! - [`surface`]: the 2.5D surface-only fluid simulation (SFS) of the paper's appendix, on a mesh
//!   built from depth, with obstacles as solid boundaries;
//! - flow files (`.flo`, `.npy`) and flow pictures (Middlebury colour wheel, arrows).
//!
//! The file formats themselves (npy, pickle, images, atomic writes) are the `formats` crate's.
#![warn(missing_docs)]

mod camera;
mod depth;
mod error;
mod euler;
mod field;
mod flow_io;
mod grid2d;
mod hints;
mod insert;
mod mask;
mod options;
mod pipeline;
mod region;
pub mod resample;
mod solver;
pub mod surface;
mod viz;

pub use camera::Camera;
pub use depth::{DepthKind, DepthMap};
pub use error::{Error, Result};
pub use euler::{EulerIntegrator, EulerTable, euler_displacement, euler_displacements};
pub use field::MotionField;
pub use flow_io::{parse_flo, read_flo, read_flow, read_flow_npy, write_flo, write_flow};
pub use grid2d::{Grid2d, Grid2dSim, simulate_2d};
pub use hints::{Hint, Hints};
pub use insert::{InsertedObject, MAX_OBJECT_SIDE, SOLID_ALPHA, solid_mask};
pub use mask::Mask;
pub use options::SimOptions;
pub use pipeline::{
    MotionInputs, MotionOutput, MotionPaths, MotionRequest, MotionSource, Simulation, build_motion,
    max_motion_speed,
};
pub use region::FluidRegion;
pub use solver::SpdSolver;
pub use surface::{SurfaceOptions, simulate_surface};
pub use viz::{VizOptions, render_flow, save_flow_png};

/// The largest working size (`--size`, square side in pixels) that any slr command takes:
/// over five times the paper's evaluation size (768). Sizes are checked against it before any
/// buffer is allocated, so that a typo (`--size 100000`) is one clear error instead of an
/// allocation that aborts the process.
pub const MAX_WORKING_SIZE: usize = 4096;

/// Checks a working size `--size` against [`MAX_WORKING_SIZE`] (and zero); `what` names the
/// option in the error.
pub fn check_working_size(size: usize, what: &str) -> Result<()> {
    if size == 0 {
        return Err(Error::Invalid {
            what: what.into(),
            reason: "must be positive".into(),
        });
    }
    if size > MAX_WORKING_SIZE {
        return Err(Error::Invalid {
            what: what.into(),
            reason: format!("{size} is larger than the largest working size, {MAX_WORKING_SIZE}"),
        });
    }
    Ok(())
}
