//! `FluidRegion`: where the fluid is and where the solids are.

use crate::{Error, Mask, Result};

/// The pixels a simulation runs on: fluid pixels (the fluid mask minus the obstacles) and solid
/// pixels (the obstacles: rocks, piers, inserted objects). Everything else is air: open
/// boundary, pressure zero, where fluid may enter or leave.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FluidRegion {
    fluid: Mask,
    solid: Mask,
}

impl FluidRegion {
    /// Builds the region from a fluid mask and an optional obstacle mask of the same size.
    ///
    /// Fails when the sizes differ or no fluid pixel remains.
    pub fn new(mask: &Mask, obstacles: Option<&Mask>) -> Result<Self> {
        let solid = match obstacles {
            Some(o) => {
                o.check_size(mask.width(), mask.height(), "obstacle mask")?;
                o.clone()
            }
            None => Mask::filled(mask.width(), mask.height(), false),
        };
        let fluid = mask.minus(&solid);
        if fluid.count() == 0 {
            return Err(Error::invalid(
                "fluid mask",
                if mask.count() == 0 {
                    "is empty (no pixel set)"
                } else {
                    "is entirely covered by obstacles"
                },
            ));
        }
        Ok(Self { fluid, solid })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.fluid.width()
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.fluid.height()
    }

    /// Fluid pixels (mask minus obstacles).
    pub fn fluid(&self) -> &Mask {
        &self.fluid
    }

    /// Solid pixels (obstacles).
    pub fn solid(&self) -> &Mask {
        &self.solid
    }
}
