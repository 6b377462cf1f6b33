//! The particles of the 2D simulation (PIC/FLIP): seeding, RK2 advection through the grid,
//! outflow and inflow, and the step that moves them between the particles and the grid.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::{Cell, Grid2d, PARTICLES_PER_AXIS, PER_CELL, sample_staggered};
use crate::{FluidRegion, MotionField, Result, SimOptions};

/// A particle: position in pixels, velocity in pixels per frame.
#[derive(Clone, Copy, Debug)]
pub(super) struct Particle {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) u: f64,
    pub(super) v: f64,
}

/// A 2D grid simulation in progress: the grid, its particles and the inflow sources.
pub struct Grid2dSim {
    grid: Grid2d,
    initial: MotionField,
    inflow: Vec<usize>,
    particles: Vec<Particle>,
    rng: ChaCha8Rng,
    flip: f64,
}

impl Grid2dSim {
    /// Builds the grid from `initial` (pixels per frame), projects it once and seeds 4 particles
    /// per fluid cell.
    pub fn new(initial: &MotionField, region: &FluidRegion, opts: &SimOptions) -> Result<Self> {
        opts.validate()?;
        initial.check_finite("initial motion")?;
        let mut grid = Grid2d::new(initial, region, opts.incompressibility)?;
        let (w, h) = (grid.w, grid.h);
        grid.project();
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        // Inflow cells: fluid cells with an air side through which the initial flow enters.
        let inflow: Vec<usize> = (0..w * h)
            .filter(|&c| {
                if grid.cells[c] != Cell::Fluid {
                    return false;
                }
                let (i, j) = (c % w, c / w);
                let air = |di: i64, dj: i64| {
                    let (x, y) = (i as i64 + di, j as i64 + dj);
                    x < 0
                        || y < 0
                        || x >= w as i64
                        || y >= h as i64
                        || grid.cells[y as usize * w + x as usize] == Cell::Air
                };
                let [u0, v0] = initial.get(i, j);
                (air(-1, 0) && u0 > 0.0)
                    || (air(1, 0) && u0 < 0.0)
                    || (air(0, -1) && v0 > 0.0)
                    || (air(0, 1) && v0 < 0.0)
            })
            .collect();
        let mut particles = Vec::new();
        for c in 0..w * h {
            if grid.cells[c] == Cell::Fluid {
                seed_cell(&mut particles, &grid, c, PER_CELL, None, &mut rng);
            }
        }
        Ok(Self {
            grid,
            initial: initial.clone(),
            inflow,
            particles,
            rng,
            flip: opts.flip as f64,
        })
    }

    /// The grid.
    pub fn grid(&self) -> &Grid2d {
        &self.grid
    }

    /// Number of particles.
    pub fn num_particles(&self) -> usize {
        self.particles.len()
    }

    /// One time step of one frame: advect, sources, particles to grid, projection, grid to
    /// particles.
    pub fn step(&mut self) {
        let (w, h) = (self.grid.w, self.grid.h);
        let grid = &self.grid;
        let max_speed = self
            .particles
            .iter()
            .map(|p| p.u.hypot(p.v))
            .fold(0.0, f64::max);
        // At most a cell per substep, and at most W + H substeps: a particle faster than that
        // leaves the grid within the frame anyway (the bound keeps a runaway velocity from
        // turning one step into an endless loop).
        let substeps = max_speed.ceil().clamp(1.0, (w + h) as f64) as usize;
        let dt = 1.0 / substeps as f64;
        // Advect with RK2 (midpoint) through the grid velocity, in substeps of at most a cell.
        // Solids stop a particle where it is; air (outflow) removes it.
        self.particles.par_iter_mut().for_each(|p| {
            let (mut x, mut y) = (p.x, p.y);
            for _ in 0..substeps {
                let (mx, my) = (
                    x + 0.5 * dt * grid.sample_u(x, y),
                    y + 0.5 * dt * grid.sample_v(x, y),
                );
                let (nx, ny) = (
                    x + dt * grid.sample_u(mx, my),
                    y + dt * grid.sample_v(mx, my),
                );
                match grid.cell_at(nx, ny) {
                    Cell::Fluid => (x, y) = (nx, ny),
                    Cell::Solid => {}
                    Cell::Air => {
                        x = f64::NAN;
                        break;
                    }
                }
            }
            (p.x, p.y) = (x, y);
        });
        self.particles.retain(|p| !p.x.is_nan());
        // Sources: refill inflow cells with particles carrying the initial velocity.
        let mut counts = vec![0u32; w * h];
        for p in &self.particles {
            counts[(p.y + 0.5) as usize * w + (p.x + 0.5) as usize] += 1;
        }
        for &c in &self.inflow {
            let missing = PER_CELL.saturating_sub(counts[c] as usize);
            if missing > 0 {
                let [u0, v0] = self.initial.get(c % w, c / w);
                seed_cell(
                    &mut self.particles,
                    &self.grid,
                    c,
                    missing,
                    Some([u0 as f64, v0 as f64]),
                    &mut self.rng,
                );
            }
        }
        // P2G, projection, G2P (PIC/FLIP).
        self.grid.transfer_to_grid(&self.particles);
        let (old_u, old_v) = (self.grid.u.clone(), self.grid.v.clone());
        self.grid.project();
        let (grid, flip) = (&self.grid, self.flip);
        self.particles.par_iter_mut().for_each(|p| {
            let (nu, nv) = (grid.sample_u(p.x, p.y), grid.sample_v(p.x, p.y));
            let du = nu - sample_staggered(&old_u, w + 1, h, p.x + 0.5, p.y);
            let dv = nv - sample_staggered(&old_v, w, h + 1, p.x, p.y + 0.5);
            p.u = flip * (p.u + du) + (1.0 - flip) * nu;
            p.v = flip * (p.v + dv) + (1.0 - flip) * nv;
        });
    }
}

/// Runs the 2D grid simulation from `initial` (pixels per frame) on `region` and returns the
/// final cell-centred motion (zero outside the fluid). `on_step(k)` is called after each step.
pub fn simulate_2d(
    initial: &MotionField,
    region: &FluidRegion,
    opts: &SimOptions,
    on_step: &mut dyn FnMut(usize),
) -> Result<MotionField> {
    let mut sim = Grid2dSim::new(initial, region, opts)?;
    for k in 0..opts.steps {
        sim.step();
        on_step(k + 1);
    }
    tracing::debug!(particles = sim.num_particles(), "2D simulation done");
    Ok(sim.grid().cell_velocity())
}

/// Adds `count` jittered particles to cell `c`, with velocity `vel` or the grid's.
fn seed_cell(
    p: &mut Vec<Particle>,
    grid: &Grid2d,
    c: usize,
    count: usize,
    vel: Option<[f64; 2]>,
    rng: &mut ChaCha8Rng,
) {
    let (i, j) = ((c % grid.w) as f64, (c / grid.w) as f64);
    let n = PARTICLES_PER_AXIS;
    for k in 0..count {
        let (a, b) = ((k % n) as f64, ((k / n) % n) as f64);
        let x = i - 0.5 + (a + rng.random_range(0.05..0.95)) / n as f64;
        let y = j - 0.5 + (b + rng.random_range(0.05..0.95)) / n as f64;
        let [u, v] = vel.unwrap_or_else(|| [grid.sample_u(x, y), grid.sample_v(x, y)]);
        p.push(Particle { x, y, u, v });
    }
}
