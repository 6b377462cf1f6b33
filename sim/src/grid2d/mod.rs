//! The 2D grid fluid simulation on the image plane (the paper's "2D" ablation, and the
//! reference the surface simulation is compared with).
//!
//! A marker-and-cell (MAC) grid with one cell per pixel: u on vertical cell faces, v on
//! horizontal ones. Cells are fluid (the fluid region), solid (obstacles: `u.n = 0` on their
//! faces) or air (outside the region and outside the image: pressure 0, an open boundary).
//! Velocity lives on particles (4 per cell, jittered, PIC/FLIP), is transferred to the faces,
//! projected (`u -= kappa * grad p` with `A p = -div u` solved by a sparse Cholesky factorised
//! once) and transferred back; particles are advected with RK2 through the grid velocity, dropped
//! where they leave into air (outflow) and re-spawned with the initial velocity in the cells where
//! the initial flow enters the region (inflow), so their number stays roughly stable.
//! Time step: one frame; velocities in pixels per frame.

use rayon::prelude::*;

use crate::{Error, FluidRegion, MotionField, Result, SpdSolver};

mod particles;

use particles::Particle;
pub use particles::{Grid2dSim, simulate_2d};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Cell {
    Air,
    Fluid,
    Solid,
}

/// The state of one face of the MAC grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Face {
    /// Between two non-fluid cells: no degree of freedom.
    Inactive,
    /// Touching a fluid cell and no solid: free.
    Active,
    /// Touching a solid: the normal velocity is zero.
    Solid,
}

/// Particles per cell along each axis.
const PARTICLES_PER_AXIS: usize = 2;
/// Particles per cell.
const PER_CELL: usize = PARTICLES_PER_AXIS * PARTICLES_PER_AXIS;

/// The MAC grid, its pressure solver and the particles.
pub struct Grid2d {
    w: usize,
    h: usize,
    cells: Vec<Cell>,
    /// u faces: `(w + 1) x h`, face `(i, j)` between cells `(i-1, j)` and `(i, j)`.
    u: Vec<f64>,
    /// v faces: `w x (h + 1)`, face `(i, j)` between cells `(i, j-1)` and `(i, j)`.
    v: Vec<f64>,
    u_faces: Vec<Face>,
    v_faces: Vec<Face>,
    /// Index of each fluid cell in the pressure system (`usize::MAX` otherwise).
    unknown: Vec<usize>,
    solver: SpdSolver,
    kappa: f64,
}

impl Grid2d {
    /// Builds the grid for `region` with face velocities from the cell-centred `initial` motion
    /// and factorises the pressure matrix.
    pub fn new(
        initial: &MotionField,
        region: &FluidRegion,
        incompressibility: f32,
    ) -> Result<Self> {
        let (w, h) = (region.width(), region.height());
        initial.check_size(w, h, "initial motion")?;
        let cells: Vec<Cell> = (0..w * h)
            .map(|i| {
                if region.solid().as_slice()[i] {
                    Cell::Solid
                } else if region.fluid().as_slice()[i] {
                    Cell::Fluid
                } else {
                    Cell::Air
                }
            })
            .collect();
        let cell = |i: i64, j: i64| -> Cell {
            if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 {
                Cell::Air
            } else {
                cells[j as usize * w + i as usize]
            }
        };
        let classify = |a: Cell, b: Cell| match (a, b) {
            (Cell::Solid, _) | (_, Cell::Solid) => Face::Solid,
            (Cell::Fluid, _) | (_, Cell::Fluid) => Face::Active,
            _ => Face::Inactive,
        };
        let mut u_faces = vec![Face::Inactive; (w + 1) * h];
        let mut u = vec![0.0; (w + 1) * h];
        let (mu, mv) = (initial.u(), initial.v());
        for j in 0..h {
            for i in 0..=w {
                let (a, b) = (cell(i as i64 - 1, j as i64), cell(i as i64, j as i64));
                let f = classify(a, b);
                u_faces[j * (w + 1) + i] = f;
                if f == Face::Active {
                    // Average of the adjacent fluid cells' initial velocity.
                    let mut s = (0.0, 0);
                    if a == Cell::Fluid {
                        s = (s.0 + mu[j * w + i - 1] as f64, s.1 + 1);
                    }
                    if b == Cell::Fluid {
                        s = (s.0 + mu[j * w + i] as f64, s.1 + 1);
                    }
                    u[j * (w + 1) + i] = s.0 / s.1 as f64;
                }
            }
        }
        let mut v_faces = vec![Face::Inactive; w * (h + 1)];
        let mut v = vec![0.0; w * (h + 1)];
        for j in 0..=h {
            for i in 0..w {
                let (a, b) = (cell(i as i64, j as i64 - 1), cell(i as i64, j as i64));
                let f = classify(a, b);
                v_faces[j * w + i] = f;
                if f == Face::Active {
                    let mut s = (0.0, 0);
                    if a == Cell::Fluid {
                        s = (s.0 + mv[(j - 1) * w + i] as f64, s.1 + 1);
                    }
                    if b == Cell::Fluid {
                        s = (s.0 + mv[j * w + i] as f64, s.1 + 1);
                    }
                    v[j * w + i] = s.0 / s.1 as f64;
                }
            }
        }
        let (unknown, solver) = Self::factorise(w, h, &cells)?;
        Ok(Self {
            w,
            h,
            cells,
            u,
            v,
            u_faces,
            v_faces,
            unknown,
            solver,
            kappa: incompressibility as f64,
        })
    }

    /// Assembles and factorises `A p = -div u` over the fluid cells. A fluid component with no
    /// air neighbour (enclosed by solids) has its pressure pinned at one cell, so that A is SPD.
    fn factorise(w: usize, h: usize, cells: &[Cell]) -> Result<(Vec<usize>, SpdSolver)> {
        let mut unknown = vec![usize::MAX; w * h];
        let mut n = 0;
        for (i, c) in cells.iter().enumerate() {
            if *c == Cell::Fluid {
                unknown[i] = n;
                n += 1;
            }
        }
        let neighbours = |i: usize| -> [Option<usize>; 4] {
            let (x, y) = (i % w, i / w);
            [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ]
        };
        let mut lower = Vec::with_capacity(3 * n);
        let mut diag = vec![0.0; n];
        let mut has_air = vec![false; n];
        for (i, c) in cells.iter().enumerate() {
            if *c != Cell::Fluid {
                continue;
            }
            let row = unknown[i];
            for nb in neighbours(i) {
                match nb.map(|k| (k, cells[k])) {
                    None | Some((_, Cell::Air)) => {
                        diag[row] += 1.0;
                        has_air[row] = true;
                    }
                    Some((_, Cell::Solid)) => {}
                    Some((k, Cell::Fluid)) => {
                        diag[row] += 1.0;
                        let col = unknown[k];
                        if col < row {
                            lower.push((row, col, -1.0));
                        }
                    }
                }
            }
        }
        // Components without an air neighbour: pin one cell each.
        let mut seen = vec![false; n];
        let mut stack = Vec::new();
        for (start, c) in cells.iter().enumerate() {
            if *c != Cell::Fluid || seen[unknown[start]] {
                continue;
            }
            let (mut open, first) = (false, unknown[start]);
            seen[first] = true;
            stack.push(start);
            while let Some(i) = stack.pop() {
                open |= has_air[unknown[i]];
                for k in neighbours(i).into_iter().flatten() {
                    if cells[k] == Cell::Fluid && !seen[unknown[k]] {
                        seen[unknown[k]] = true;
                        stack.push(k);
                    }
                }
            }
            if !open {
                diag[first] += 1.0;
            }
        }
        for (row, d) in diag.into_iter().enumerate() {
            if d == 0.0 {
                return Err(Error::Solver(format!(
                    "fluid cell {row} has no free neighbour"
                )));
            }
            lower.push((row, row, d));
        }
        Ok((unknown, SpdSolver::new(n, &lower)?))
    }

    /// Width in cells.
    pub fn width(&self) -> usize {
        self.w
    }

    /// Height in cells.
    pub fn height(&self) -> usize {
        self.h
    }

    /// Discrete divergence `u(i+1) - u(i) + v(j+1) - v(j)` of every fluid cell (row-major,
    /// 0 elsewhere), pixels per frame per pixel.
    pub fn divergence(&self) -> Vec<f64> {
        let (w, h) = (self.w, self.h);
        let mut div = vec![0.0; w * h];
        for j in 0..h {
            for i in 0..w {
                if self.cells[j * w + i] == Cell::Fluid {
                    div[j * w + i] = self.u[j * (w + 1) + i + 1] - self.u[j * (w + 1) + i]
                        + self.v[(j + 1) * w + i]
                        - self.v[j * w + i];
                }
            }
        }
        div
    }

    /// Largest |normal velocity| over the faces that touch a solid, pixels per frame.
    pub fn max_solid_normal_velocity(&self) -> f64 {
        let on = |faces: &[Face], vals: &[f64]| {
            faces
                .iter()
                .zip(vals)
                .filter(|(f, _)| **f == Face::Solid)
                .map(|(_, v)| v.abs())
                .fold(0.0, f64::max)
        };
        on(&self.u_faces, &self.u).max(on(&self.v_faces, &self.v))
    }

    /// Pressure projection: solves `A p = -div u` and applies `u -= kappa * grad p` on the
    /// active faces; faces touching solids are set to zero.
    pub fn project(&mut self) {
        let (w, h) = (self.w, self.h);
        let div = self.divergence();
        let mut p = vec![0.0; self.solver.len()];
        for (i, &k) in self.unknown.iter().enumerate() {
            if k != usize::MAX {
                p[k] = -div[i];
            }
        }
        self.solver.solve_in_place(&mut p);
        let pressure = |i: i64, j: i64| -> f64 {
            if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 {
                return 0.0;
            }
            let k = self.unknown[j as usize * w + i as usize];
            if k == usize::MAX { 0.0 } else { p[k] }
        };
        for j in 0..h {
            for i in 0..=w {
                let f = j * (w + 1) + i;
                match self.u_faces[f] {
                    Face::Active => {
                        self.u[f] -= self.kappa
                            * (pressure(i as i64, j as i64) - pressure(i as i64 - 1, j as i64))
                    }
                    Face::Solid => self.u[f] = 0.0,
                    Face::Inactive => {}
                }
            }
        }
        for j in 0..=h {
            for i in 0..w {
                let f = j * w + i;
                match self.v_faces[f] {
                    Face::Active => {
                        self.v[f] -= self.kappa
                            * (pressure(i as i64, j as i64) - pressure(i as i64, j as i64 - 1))
                    }
                    Face::Solid => self.v[f] = 0.0,
                    Face::Inactive => {}
                }
            }
        }
    }

    /// The cell-centred velocity (mean of each cell's two u and two v faces) on fluid cells,
    /// zero elsewhere, pixels per frame.
    pub fn cell_velocity(&self) -> MotionField {
        let w = self.w;
        MotionField::from_fn(self.w, self.h, |i, j| {
            if self.cells[j * w + i] != Cell::Fluid {
                return [0.0, 0.0];
            }
            let u = 0.5 * (self.u[j * (w + 1) + i] + self.u[j * (w + 1) + i + 1]);
            let v = 0.5 * (self.v[j * w + i] + self.v[(j + 1) * w + i]);
            [u as f32, v as f32]
        })
    }

    /// Bilinear sample of the u faces at pixel position `(x, y)`.
    #[inline(always)]
    fn sample_u(&self, x: f64, y: f64) -> f64 {
        sample_staggered(&self.u, self.w + 1, self.h, x + 0.5, y)
    }

    /// Bilinear sample of the v faces at pixel position `(x, y)`.
    #[inline(always)]
    fn sample_v(&self, x: f64, y: f64) -> f64 {
        sample_staggered(&self.v, self.w, self.h + 1, x, y + 0.5)
    }

    /// The cell containing pixel position `(x, y)` (cells are centred on integers).
    #[inline]
    fn cell_at(&self, x: f64, y: f64) -> Cell {
        let (i, j) = (x + 0.5, y + 0.5);
        if !(i >= 0.0 && j >= 0.0 && i < self.w as f64 && j < self.h as f64) {
            Cell::Air
        } else {
            self.cells[j as usize * self.w + i as usize]
        }
    }

    /// Particle-to-grid transfer: each active face takes the weighted mean of the particles
    /// around it; faces no particle reaches keep their value.
    fn transfer_to_grid(&mut self, particles: &[Particle]) {
        let (w, h) = (self.w, self.h);
        let (nu, nv) = (self.u.len(), self.v.len());
        // One accumulator per thread, then a merge.
        let chunk = particles
            .len()
            .div_ceil(rayon::current_num_threads())
            .max(1);
        let acc = particles
            .par_chunks(chunk)
            .map(|ps| {
                let (mut su, mut wu, mut sv, mut wv) =
                    (vec![0.0; nu], vec![0.0; nu], vec![0.0; nv], vec![0.0; nv]);
                for p in ps {
                    splat(&mut su, &mut wu, w + 1, h, p.x + 0.5, p.y, p.u);
                    splat(&mut sv, &mut wv, w, h + 1, p.x, p.y + 0.5, p.v);
                }
                [su, wu, sv, wv]
            })
            .reduce_with(|mut a, b| {
                for (x, y) in a.iter_mut().zip(&b) {
                    x.iter_mut().zip(y).for_each(|(p, q)| *p += q);
                }
                a
            });
        let Some([su, wu, sv, wv]) = acc else { return };
        for (f, face) in self.u_faces.iter().enumerate() {
            if *face == Face::Active && wu[f] > 1e-9 {
                self.u[f] = su[f] / wu[f];
            }
        }
        for (f, face) in self.v_faces.iter().enumerate() {
            if *face == Face::Active && wv[f] > 1e-9 {
                self.v[f] = sv[f] / wv[f];
            }
        }
    }
}

/// Bilinear sample of a staggered component stored as `nx x ny` at grid position `(gx, gy)`.
/// (Coordinates are clamped to be non-negative, so truncation is `floor`, without a libm call.)
#[inline(always)]
fn sample_staggered(vals: &[f64], nx: usize, ny: usize, gx: f64, gy: f64) -> f64 {
    let gx = gx.clamp(0.0, (nx - 1) as f64);
    let gy = gy.clamp(0.0, (ny - 1) as f64);
    let (i0, j0) = (gx as usize, gy as usize);
    let (i1, j1) = ((i0 + 1).min(nx - 1), (j0 + 1).min(ny - 1));
    let (tx, ty) = (gx - i0 as f64, gy - j0 as f64);
    let top = vals[j0 * nx + i0] * (1.0 - tx) + vals[j0 * nx + i1] * tx;
    let bot = vals[j1 * nx + i0] * (1.0 - tx) + vals[j1 * nx + i1] * tx;
    top * (1.0 - ty) + bot * ty
}

#[inline]
fn splat(sum: &mut [f64], wsum: &mut [f64], nx: usize, ny: usize, gx: f64, gy: f64, val: f64) {
    if gx < 0.0 || gy < 0.0 || gx > (nx - 1) as f64 || gy > (ny - 1) as f64 {
        return;
    }
    let (i0, j0) = (gx as usize, gy as usize);
    let (tx, ty) = (gx - i0 as f64, gy - j0 as f64);
    for (di, dj, wt) in [
        (0, 0, (1.0 - tx) * (1.0 - ty)),
        (1, 0, tx * (1.0 - ty)),
        (0, 1, (1.0 - tx) * ty),
        (1, 1, tx * ty),
    ] {
        let (i, j) = (i0 + di, j0 + dj);
        if i < nx && j < ny && wt > 0.0 {
            sum[j * nx + i] += wt * val;
            wsum[j * nx + i] += wt;
        }
    }
}
