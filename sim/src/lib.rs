//! Motion fields for slr, on the CPU and without neural networks.
//!
//! - [`MotionField`] (`[2, H, W]`, pixels per frame), [`Mask`], [`Hints`] and the paper's
//!   Gaussian-weighted densification of hints into an initial motion;
//! - [`EulerIntegrator`]: displacements over N frames exactly as the official code, incrementally;
//! - [`simulate_2d`]: the 2D grid fluid simulation on the image plane (PIC/FLIP, MAC grid);
//! - [`surface`]: the 2.5D surface-only fluid simulation (SFS) of the paper's appendix, on a mesh
//!   built from depth, with obstacles as solid boundaries;
//! - flow files (`.flo`, `.npy`), flow pictures (Middlebury colour wheel, arrows), and a
//!   [`pickle`] reader that never executes code (numpy arrays, PyTorch checkpoint metadata).
#![warn(missing_docs)]

mod camera;
mod depth;
mod error;
mod euler;
mod field;
mod flow_io;
mod grid2d;
mod hints;
pub mod image_io;
mod mask;
pub mod npy;
mod options;
pub mod pickle;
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
pub use flow_io::{read_flo, read_flow, read_flow_npy, write_flo, write_flow};
pub use grid2d::{Grid2d, Grid2dSim, simulate_2d};
pub use hints::{Hint, Hints};
pub use mask::Mask;
pub use options::SimOptions;
pub use pipeline::{
    MotionInputs, MotionOutput, MotionPaths, MotionRequest, MotionSource, Simulation, build_motion,
};
pub use region::FluidRegion;
pub use solver::SpdSolver;
pub use surface::{SurfaceOptions, simulate_surface};
pub use viz::{VizOptions, render_flow, save_flow_png};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, then a rename, so a
/// reader never sees a half-written file.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}
