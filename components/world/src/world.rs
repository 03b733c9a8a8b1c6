//! A world to plan in: its bounds, its obstacles, and a distance field over both.

use nalgebra::{Isometry2, Vector2};
use parry2d::shape::{Cuboid, SharedShape};

use crate::WorldError;
use crate::distance::DistanceField;
use crate::grid::{Cell, OccupancyGrid};
use crate::scene::{Bounds, Obstacle, Scene};

/// The obstacles, in the representation they came in.
#[derive(Debug, Clone)]
pub enum Geometry {
    /// Analytic shapes, each with its parry2d shape, and a bucket grid to find the ones near a point.
    Scene {
        /// The obstacles as given.
        obstacles: Vec<Obstacle>,
        /// Pose and parry2d shape of each obstacle.
        shapes: Vec<(Isometry2<f64>, SharedShape)>,
        /// Obstacle indices per bucket.
        buckets: Buckets,
    },
    /// An occupancy grid; `blocked` marks the cells treated as obstacles.
    Grid {
        /// The grid as given.
        grid: OccupancyGrid,
        /// One flag a cell: occupied, or unknown when unknown cells are obstacles.
        blocked: Vec<bool>,
        /// A parry2d square of one cell, centred at its origin.
        cell_shape: SharedShape,
    },
}

/// A coarse uniform grid of obstacle indices, by bounding-box overlap.
#[derive(Debug, Clone)]
pub struct Buckets {
    origin: [f64; 2],
    size: f64,
    cols: usize,
    rows: usize,
    lists: Vec<Vec<u32>>,
}

impl Buckets {
    fn new(bounds: &Bounds, obstacles: &[Obstacle]) -> Self {
        let size = (bounds.width().max(bounds.height()) / 64.0).max(0.5);
        let cols = (bounds.width() / size).ceil().max(1.0) as usize;
        let rows = (bounds.height() / size).ceil().max(1.0) as usize;
        let mut b = Self { origin: [bounds.xmin, bounds.ymin], size, cols, rows, lists: vec![Vec::new(); cols * rows] };
        for (i, o) in obstacles.iter().enumerate() {
            let (c0, r0, c1, r1) = b.range(o.aabb());
            for r in r0..=r1 {
                for c in c0..=c1 {
                    b.lists[r * cols + c].push(i as u32);
                }
            }
        }
        b
    }

    fn range(&self, [x0, y0, x1, y1]: [f64; 4]) -> (usize, usize, usize, usize) {
        let cl = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
        (
            cl((x0 - self.origin[0]) / self.size, self.cols),
            cl((y0 - self.origin[1]) / self.size, self.rows),
            cl((x1 - self.origin[0]) / self.size, self.cols),
            cl((y1 - self.origin[1]) / self.size, self.rows),
        )
    }

    /// Calls `f` with the index of every obstacle whose box may overlap `aabb`
    /// (`[xmin, ymin, xmax, ymax]`); an index can come more than once. Stops when `f` returns true
    /// and returns whether it did.
    pub fn any(&self, aabb: [f64; 4], mut f: impl FnMut(usize) -> bool) -> bool {
        let (c0, r0, c1, r1) = self.range(aabb);
        for r in r0..=r1 {
            for c in c0..=c1 {
                for &i in &self.lists[r * self.cols + c] {
                    if f(i as usize) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// A world: bounds the robot must stay inside, obstacles it must not touch, and a distance field.
#[derive(Debug, Clone)]
pub struct World {
    /// The footprint must lie inside these (inclusive).
    pub bounds: Bounds,
    /// The obstacles.
    pub geometry: Geometry,
    /// Distance field over the bounds, for the fast accept/reject of the checker.
    pub field: DistanceField,
    /// Where uniform samples are drawn: the bounds for a scene, the box of known-free cells for a grid.
    pub sampling_bounds: Bounds,
}

impl World {
    /// Builds the world of a scene. The distance raster has cells of `resolution` metres
    /// (default: the larger side / 1024, clamped to [0.025, 0.1] m); it only affects speed.
    pub fn from_scene(scene: &Scene, resolution: Option<f64>) -> Result<Self, WorldError> {
        scene.validate()?;
        let b = scene.bounds;
        let res = resolution.unwrap_or_else(|| (b.width().max(b.height()) / 1024.0).clamp(0.025, 0.1));
        crate::require_positive("resolution", res)?;
        let width = (b.width() / res).ceil() as usize;
        let height = (b.height() / res).ceil() as usize;
        // A cell is blocked when its centre lies within half a cell diagonal of an obstacle, so
        // the blocked cells cover every obstacle point (see DistanceField docs for the bounds).
        let reach = res * std::f64::consts::FRAC_1_SQRT_2;
        let mut blocked = vec![false; width * height];
        for o in &scene.obstacles {
            let [x0, y0, x1, y1] = o.aabb();
            let c0 = (((x0 - reach - b.xmin) / res).floor().max(0.0)) as usize;
            let r0 = (((y0 - reach - b.ymin) / res).floor().max(0.0)) as usize;
            let c1 = ((((x1 + reach - b.xmin) / res).ceil()).max(0.0) as usize).min(width);
            let r1 = ((((y1 + reach - b.ymin) / res).ceil()).max(0.0) as usize).min(height);
            for r in r0..r1 {
                for c in c0..c1 {
                    let (x, y) = (b.xmin + (c as f64 + 0.5) * res, b.ymin + (r as f64 + 0.5) * res);
                    if o.distance_to_point(x, y) <= reach {
                        blocked[r * width + c] = true;
                    }
                }
            }
        }
        let field = DistanceField::compute(width, height, res, [b.xmin, b.ymin], &blocked);
        let shapes = scene.obstacles.iter().map(Obstacle::shape).collect();
        let buckets = Buckets::new(&b, &scene.obstacles);
        Ok(Self { bounds: b, geometry: Geometry::Scene { obstacles: scene.obstacles.clone(), shapes, buckets }, field, sampling_bounds: b })
    }

    /// Builds the world of an occupancy grid; with `unknown_is_obstacle` unknown cells block.
    pub fn from_grid(grid: OccupancyGrid, unknown_is_obstacle: bool) -> Result<Self, WorldError> {
        let blocked: Vec<bool> =
            grid.cells.iter().map(|c| matches!(c, Cell::Occupied) || (unknown_is_obstacle && matches!(c, Cell::Unknown))).collect();
        let res = grid.resolution;
        let bounds = Bounds {
            xmin: grid.origin[0],
            ymin: grid.origin[1],
            xmax: grid.origin[0] + grid.width as f64 * res,
            ymax: grid.origin[1] + grid.height as f64 * res,
        };
        let field = DistanceField::compute(grid.width, grid.height, res, grid.origin, &blocked);
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        for r in 0..grid.height {
            for c in 0..grid.width {
                if !blocked[r * grid.width + c] {
                    c0 = c0.min(c);
                    r0 = r0.min(r);
                    c1 = c1.max(c);
                    r1 = r1.max(r);
                }
            }
        }
        if c0 == usize::MAX {
            return Err(WorldError::invalid("cells", "the map has no free cell"));
        }
        let sampling_bounds = Bounds {
            xmin: grid.origin[0] + c0 as f64 * res,
            ymin: grid.origin[1] + r0 as f64 * res,
            xmax: grid.origin[0] + (c1 + 1) as f64 * res,
            ymax: grid.origin[1] + (r1 + 1) as f64 * res,
        };
        let cell_shape = SharedShape::new(Cuboid::new(Vector2::new(res / 2.0, res / 2.0)));
        Ok(Self { bounds, geometry: Geometry::Grid { grid, blocked, cell_shape }, field, sampling_bounds })
    }

    /// The world as an occupancy grid: a grid world's own grid; a scene rasterised at
    /// `resolution` over its bounds, a cell occupied when any obstacle point lies in it (the
    /// cell's centre within half a cell diagonal of the obstacle: conservative, never misses one).
    pub fn to_grid(&self, resolution: f64) -> Result<OccupancyGrid, WorldError> {
        match &self.geometry {
            Geometry::Grid { grid, .. } => Ok(grid.clone()),
            Geometry::Scene { obstacles, .. } => {
                crate::require_positive("resolution", resolution)?;
                let b = self.bounds;
                let width = (b.width() / resolution).ceil() as usize;
                let height = (b.height() / resolution).ceil() as usize;
                let reach = resolution * std::f64::consts::FRAC_1_SQRT_2;
                let mut cells = vec![Cell::Free; width * height];
                for o in obstacles {
                    let [x0, y0, x1, y1] = o.aabb();
                    let c0 = ((x0 - reach - b.xmin) / resolution).floor().max(0.0) as usize;
                    let r0 = ((y0 - reach - b.ymin) / resolution).floor().max(0.0) as usize;
                    let c1 = (((x1 + reach - b.xmin) / resolution).ceil().max(0.0) as usize).min(width);
                    let r1 = (((y1 + reach - b.ymin) / resolution).ceil().max(0.0) as usize).min(height);
                    for r in r0..r1 {
                        for c in c0..c1 {
                            let (x, y) = (b.xmin + (c as f64 + 0.5) * resolution, b.ymin + (r as f64 + 0.5) * resolution);
                            if o.distance_to_point(x, y) <= reach {
                                cells[r * width + c] = Cell::Occupied;
                            }
                        }
                    }
                }
                OccupancyGrid::new(width, height, resolution, [b.xmin, b.ymin], cells)
            }
        }
    }

    /// Whether a point lies in an obstacle (for a grid: in a blocked cell; outside the bounds counts).
    pub fn point_blocked(&self, x: f64, y: f64) -> bool {
        if !self.bounds.contains(x, y) {
            return true;
        }
        match &self.geometry {
            Geometry::Scene { obstacles, buckets, .. } => buckets.any([x, y, x, y], |i| obstacles[i].distance_to_point(x, y) <= 0.0),
            Geometry::Grid { grid, blocked, .. } => match grid.cell_of(x, y) {
                Some((c, r)) => blocked[r * grid.width + c],
                None => true,
            },
        }
    }
}
