//! The likelihood field of a map (Thrun et al., *Probabilistic Robotics* §6.4, AMCL's
//! `likelihood_field` model): for every cell the log-likelihood of a beam ending there, from its
//! distance to the nearest obstacle surface (merlin's exact distance transform, outside an
//! obstacle to its nearest occupied cell and inside it to its nearest free one), interpolated
//! bilinearly between cell centres so the weight changes smoothly with the pose. The map's edge
//! counts as a wall (merlin's worlds block everything outside their bounds, and so does the
//! simulated range sensor). Also the cells with room for the robot, where random particles are drawn.

use merlin_world::{Cell, DistanceField, OccupancyGrid};
use rand::RngExt;

use crate::LocalisationConfig;
use crate::pose::Se2;

/// What every likelihood field of a map shares, computed once per map: for each cell (of the grid
/// framed by a ring of occupied cells) the distance from its centre to the nearest obstacle
/// surface, and the cells with room for the robot.
#[derive(Debug, Clone)]
pub struct Surfaces {
    width: usize,
    height: usize,
    resolution: f64,
    origin: [f64; 2],
    /// Distance [m] to the nearest obstacle surface, row-major from the bottom row.
    dist: Vec<f32>,
    /// Cells whose centre has the clearance asked for, for random particles.
    free: Vec<u32>,
}

impl Surfaces {
    /// The surfaces of `grid`; free cells are those with `free_clearance` [m] of room.
    pub fn of(grid: &OccupancyGrid, free_clearance: f64) -> Self {
        // the map's edge is a wall, as merlin's worlds have it (outside the bounds is blocked): the
        // field covers the grid framed by a ring of occupied cells
        let (width, height) = (grid.width + 2, grid.height + 2);
        let inner = |i: usize| {
            let (c, r) = (i % width, i / width);
            (c > 0 && r > 0 && c < width - 1 && r < height - 1).then(|| grid.get(c - 1, r - 1))
        };
        let blocked: Vec<bool> = (0..width * height).map(|i| inner(i).is_none_or(|c| c == Cell::Occupied)).collect();
        let origin = [grid.origin[0] - grid.resolution, grid.origin[1] - grid.resolution];
        let df = DistanceField::compute(width, height, grid.resolution, origin, &blocked);
        // inside an obstacle, the depth to its surface: a beam ending deep in a thick wall is as
        // unlikely as one ending in the open (else a pose shifted towards the wall fits as well)
        let open: Vec<bool> = blocked.iter().map(|b| !b).collect();
        let depth = DistanceField::compute(width, height, grid.resolution, origin, &open);
        let half = (grid.resolution / 2.0) as f32;
        // the surface lies between an occupied and a free cell, half a cell from either centre; a
        // rasterised scene marks the cells within a half diagonal of an obstacle
        // (merlin_world::World::to_grid), so the first 0.7 cells of depth count as surface
        let dist =
            (0..width * height).map(|i| if blocked[i] { depth.dist[i] - half - 1.4 * half } else { df.dist[i] - half }.max(0.0)).collect();
        let free = (0..width * height)
            .filter(|&i| inner(i) == Some(Cell::Free) && df.dist[i] as f64 >= free_clearance)
            .map(|i| i as u32)
            .collect();
        Self { width, height, resolution: grid.resolution, origin, dist, free }
    }
}

/// A map's beam-end log-likelihoods and its free space.
#[derive(Debug, Clone)]
pub struct LikelihoodField {
    width: usize,
    height: usize,
    resolution: f64,
    origin: [f64; 2],
    /// ln p(beam end in this cell), row-major from the bottom row.
    log_p: Vec<f32>,
    /// ln p of a beam end off the map (the uniform part alone).
    log_off: f32,
    /// The largest ln p of any cell.
    log_best: f32,
    /// Cells whose centre has `free_clearance` of room, for random particles.
    free: Vec<u32>,
}

impl LikelihoodField {
    /// The field of `grid` for the beam model of `cfg` with a hit spread of `sigma_hit` [m],
    /// beams reaching `range_max` [m].
    pub fn new(grid: &OccupancyGrid, cfg: &LocalisationConfig, sigma_hit: f64, range_max: f64) -> Self {
        Self::of(&Surfaces::of(grid, cfg.free_clearance), cfg, sigma_hit, range_max)
    }

    /// The field of a map's `surfaces` (see [`LikelihoodField::new`]).
    pub fn of(surfaces: &Surfaces, cfg: &LocalisationConfig, sigma_hit: f64, range_max: f64) -> Self {
        let uniform = cfg.z_rand / range_max.max(1e-3);
        let denom = 2.0 * sigma_hit * sigma_hit;
        let log_p: Vec<f32> =
            surfaces.dist.iter().map(|&d| ((cfg.z_hit * (-(d as f64).powi(2) / denom).exp()) + uniform).ln() as f32).collect();
        let Surfaces { width, height, resolution, origin, .. } = *surfaces;
        let log_off = uniform.ln() as f32;
        let log_best = log_p.iter().copied().fold(log_off, f32::max);
        Self { width, height, resolution, origin, log_p, log_off, log_best, free: surfaces.free.clone() }
    }

    /// ln p of a beam ending at (x, y), bilinear between the four nearest cell centres.
    #[inline]
    pub fn log_likelihood(&self, x: f64, y: f64) -> f32 {
        let u = (x - self.origin[0]) / self.resolution - 0.5;
        let v = (y - self.origin[1]) / self.resolution - 0.5;
        if !(u >= 0.0 && v >= 0.0) {
            return self.log_off;
        }
        let (c, r) = (u as usize, v as usize);
        if c + 1 >= self.width || r + 1 >= self.height {
            return self.log_off;
        }
        let (fu, fv) = ((u - c as f64) as f32, (v - r as f64) as f32);
        let i = r * self.width + c;
        let (a, b) = (self.log_p[i], self.log_p[i + 1]);
        let (d, e) = (self.log_p[i + self.width], self.log_p[i + self.width + 1]);
        let low = a + (b - a) * fu;
        let high = d + (e - d) * fu;
        low + (high - low) * fv
    }

    /// ln p of a beam ending at (x, y), the value of the cell it lies in (no interpolation): what
    /// the global search's coarse pass reads, there by whole-cell offsets
    /// ([`Self::log_likelihood_cell`]).
    #[inline]
    pub fn log_likelihood_nearest(&self, x: f64, y: f64) -> f32 {
        let u = (x - self.origin[0]) / self.resolution;
        let v = (y - self.origin[1]) / self.resolution;
        if !(u >= 0.0 && v >= 0.0) {
            return self.log_off;
        }
        let (c, r) = (u as usize, v as usize);
        if c >= self.width || r >= self.height {
            return self.log_off;
        }
        self.log_p[r * self.width + c]
    }

    /// Whether (x, y) is a cell with room for the robot.
    pub fn is_free(&self, x: f64, y: f64) -> bool {
        let c = ((x - self.origin[0]) / self.resolution).floor();
        let r = ((y - self.origin[1]) / self.resolution).floor();
        if c < 0.0 || r < 0.0 || c as usize >= self.width || r as usize >= self.height {
            return false;
        }
        let i = (r as usize * self.width + c as usize) as u32;
        self.free.binary_search(&i).is_ok()
    }

    /// The cells (column, row) with room for the robot whose column and row are multiples of
    /// `every`: a lattice over the free space, `every` cells apart.
    pub fn free_lattice_cells(&self, every: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        let every = every.max(1);
        self.free.iter().map(|&i| (i as usize % self.width, i as usize / self.width)).filter(move |(c, r)| c % every == 0 && r % every == 0)
    }

    /// The centres of [`Self::free_lattice_cells`].
    pub fn free_lattice(&self, every: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.free_lattice_cells(every).map(|(c, r)| self.cell_centre(c, r))
    }

    /// The centre of cell (column, row) [m].
    pub fn cell_centre(&self, col: usize, row: usize) -> (f64, f64) {
        (self.origin[0] + (col as f64 + 0.5) * self.resolution, self.origin[1] + (row as f64 + 0.5) * self.resolution)
    }

    /// ln p of a beam ending in cell (column, row), off the map the uniform part alone: the
    /// global search's coarse pass, which works in whole cells.
    #[inline]
    pub fn log_likelihood_cell(&self, col: i64, row: i64) -> f32 {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            return self.log_off;
        }
        self.log_p[row as usize * self.width + col as usize]
    }

    /// The cell size [m].
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The largest ln p of any beam end (one on an obstacle's surface).
    pub fn best_log_likelihood(&self) -> f32 {
        self.log_best
    }

    /// Cells with room for the robot.
    pub fn free_cells(&self) -> usize {
        self.free.len()
    }

    /// A pose drawn uniformly over the free space (any heading), or `None` if there is none.
    pub fn random_pose(&self, rng: &mut impl rand::Rng) -> Option<Se2> {
        if self.free.is_empty() {
            return None;
        }
        let i = self.free[rng.random_range(0..self.free.len())] as usize;
        let (c, r) = (i % self.width, i / self.width);
        let x = self.origin[0] + (c as f64 + rng.random::<f64>()) * self.resolution;
        let y = self.origin[1] + (r as f64 + rng.random::<f64>()) * self.resolution;
        Some(Se2::new(x, y, rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 × 4 m room at 5 cm with walls one cell thick.
    pub(crate) fn room() -> OccupancyGrid {
        let n = 80;
        let cells = (0..n * n)
            .map(|i| {
                let (c, r) = (i % n, i / n);
                if c == 0 || r == 0 || c == n - 1 || r == n - 1 { Cell::Occupied } else { Cell::Free }
            })
            .collect();
        OccupancyGrid::new(n, n, 0.05, [0.0, 0.0], cells).unwrap()
    }

    #[test]
    fn beam_ends_on_a_wall_are_likelier_than_in_the_open() {
        let cfg = LocalisationConfig::default();
        let f = LikelihoodField::new(&room(), &cfg, cfg.sigma_hit, 6.0);
        let on_wall = f.log_likelihood(0.025, 2.0);
        let near = f.log_likelihood(0.1, 2.0);
        let open = f.log_likelihood(2.0, 2.0);
        assert!(on_wall > near && near > open, "{on_wall} {near} {open}");
        assert!((open - f.log_off).abs() < 1e-3, "far from walls only the uniform part is left");
        assert_eq!(f.log_likelihood(-1.0, 2.0), f.log_off);
        assert!(f.is_free(2.0, 2.0) && !f.is_free(0.05, 2.0), "the wall's neighbourhood has no room");
        let mut rng = <rand::rngs::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        for _ in 0..100 {
            let p = f.random_pose(&mut rng).unwrap();
            assert!(f.is_free(p.x, p.y), "{p:?}");
        }
    }
}
