//! Options shared by the simulations.

/// Parameters of a fluid simulation run (2D grid or surface).
#[derive(Clone, Debug, PartialEq)]
pub struct SimOptions {
    /// Number of time steps of one frame each.
    pub steps: usize,
    /// Weak-incompressibility factor kappa: the projection applies `u - kappa * grad p`.
    /// 1.0 is a full projection; the paper uses 0.75.
    pub incompressibility: f32,
    /// PIC/FLIP blend for the particle update: 0 = pure PIC (diffusive), 1 = pure FLIP.
    pub flip: f32,
    /// Seed for the particle jitter.
    pub seed: u64,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            steps: 60,
            incompressibility: 0.75,
            flip: 0.9,
            seed: 0,
        }
    }
}

impl SimOptions {
    /// Checks the ranges; `Err` names the option.
    pub fn validate(&self) -> crate::Result<()> {
        if !(self.incompressibility > 0.0 && self.incompressibility <= 1.0) {
            return Err(crate::Error::invalid(
                "--incompressibility",
                format!("must be in (0, 1], got {}", self.incompressibility),
            ));
        }
        if !(0.0..=1.0).contains(&self.flip) {
            return Err(crate::Error::invalid(
                "flip",
                format!("must be in [0, 1], got {}", self.flip),
            ));
        }
        Ok(())
    }
}
