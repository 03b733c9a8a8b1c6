//! The footprint collision checker: is the robot at (x, y, theta) free? With relief zones
//! (crate::relief), a smaller footprint is checked near where the robot stands or must go.

use std::sync::Arc;

use nalgebra::{Isometry2, Point2};
use parry2d::query;
use parry2d::shape::SharedShape;

use crate::footprint::Footprint;
use crate::relief::ReliefZone;
use crate::world::{Geometry, World};

/// Checks a footprint against a world. Cheap to clone (the world is shared).
#[derive(Clone)]
pub struct CollisionChecker {
    world: Arc<World>,
    footprint: Footprint,
    shape: SharedShape,
    r_out: f64,
    r_in: f64,
    /// Relief zones, each with a checker per ring (those have no relief of their own).
    relief: Arc<[(ReliefZone, Vec<CollisionChecker>)]>,
}

impl std::fmt::Debug for CollisionChecker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let zones: Vec<&ReliefZone> = self.relief.iter().map(|(z, _)| z).collect();
        f.debug_struct("CollisionChecker").field("footprint", &self.footprint).field("relief", &zones).finish_non_exhaustive()
    }
}

impl CollisionChecker {
    /// A checker of `footprint` in `world`.
    pub fn new(world: Arc<World>, footprint: Footprint) -> Self {
        Self {
            shape: footprint.shape(),
            r_out: footprint.outer_radius(),
            r_in: footprint.inner_radius(),
            world,
            footprint,
            relief: Arc::new([]),
        }
    }

    /// The same checker with `zones` of relief: a pose whose reference point lies in a zone's
    /// ring is free when the ring's footprint is (any zone's, where zones overlap).
    pub fn with_relief(mut self, zones: Vec<ReliefZone>) -> Self {
        let world = self.world.clone();
        self.relief = zones
            .into_iter()
            .map(|z| {
                let checkers = z.rings.iter().map(|(_, f)| CollisionChecker::new(world.clone(), *f)).collect();
                (z, checkers)
            })
            .collect();
        self
    }

    /// The relief zones (empty without).
    pub fn relief(&self) -> Vec<ReliefZone> {
        self.relief.iter().map(|(z, _)| z.clone()).collect()
    }

    /// The same footprint and relief checked against another world (a new map).
    pub fn on_world(&self, world: Arc<World>) -> Self {
        CollisionChecker::new(world, self.footprint).with_relief(self.relief())
    }

    /// Within a relief zone: whether any ring holding (x, y) is free there; `None` outside.
    fn relieved(&self, x: f64, y: f64, theta: f64) -> Option<bool> {
        let mut inside = false;
        for (zone, checkers) in self.relief.iter() {
            if let Some((i, _)) = zone.footprint_at(x, y) {
                if checkers[i].is_valid(x, y, theta) {
                    return Some(true);
                }
                inside = true;
            }
        }
        inside.then_some(false)
    }

    /// The world checked against.
    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// The footprint checked.
    pub fn footprint(&self) -> &Footprint {
        &self.footprint
    }

    /// Whether the footprint at (x, y, theta) lies inside the bounds and touches no obstacle.
    /// Exact to the scene geometry, or to the grid's cells.
    #[inline]
    pub fn is_valid(&self, x: f64, y: f64, theta: f64) -> bool {
        if !(x.is_finite() && y.is_finite() && theta.is_finite()) {
            return false;
        }
        if !self.relief.is_empty()
            && let Some(free) = self.relieved(x, y, theta)
        {
            return free;
        }
        let b = &self.world.bounds;
        if self.world_aabb(x, y, theta).is_none_or(|[x0, y0, x1, y1]| x0 < b.xmin || y0 < b.ymin || x1 > b.xmax || y1 > b.ymax) {
            return false;
        }
        let off = self.footprint.center_offset();
        let (s, c) = theta.sin_cos();
        let (cx, cy) = (x + off * c, y + off * s);
        let Some(d) = self.world.field.at(cx, cy) else {
            return false;
        };
        let slack = self.world.field.slack();
        if d - slack > self.r_out {
            return true;
        }
        if d + slack <= self.r_in {
            return false;
        }
        !self.exact_collides(x, y, theta)
    }

    /// Axis-aligned box of the footprint in the world; `None` for a disc is never returned.
    fn world_aabb(&self, x: f64, y: f64, theta: f64) -> Option<[f64; 4]> {
        Some(self.footprint.world_aabb(x, y, theta))
    }

    fn exact_collides(&self, x: f64, y: f64, theta: f64) -> bool {
        let aabb = self.world_aabb(x, y, theta).expect("finite pose");
        match (&self.world.geometry, self.footprint) {
            (Geometry::Scene { obstacles, buckets, .. }, Footprint::Disc { radius }) => {
                buckets.any(aabb, |i| obstacles[i].distance_to_point(x, y) <= radius)
            }
            (Geometry::Scene { shapes, buckets, .. }, Footprint::Rectangle { .. }) => {
                let pose = self.footprint.center_pose(x, y, theta);
                buckets.any(aabb, |i| {
                    let (iso, shape) = &shapes[i];
                    query::intersection_test(&pose, self.shape.as_ref(), iso, shape.as_ref()).unwrap_or(true)
                })
            }
            (Geometry::Grid { grid, blocked, cell_shape }, fp) => {
                let res = grid.resolution;
                let c0 = ((aabb[0] - grid.origin[0]) / res).floor().max(0.0) as usize;
                let r0 = ((aabb[1] - grid.origin[1]) / res).floor().max(0.0) as usize;
                let c1 = (((aabb[2] - grid.origin[0]) / res).floor().max(0.0) as usize).min(grid.width - 1);
                let r1 = (((aabb[3] - grid.origin[1]) / res).floor().max(0.0) as usize).min(grid.height - 1);
                let pose = fp.center_pose(x, y, theta);
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        if !blocked[r * grid.width + c] {
                            continue;
                        }
                        let [qx, qy] = grid.cell_center(c, r);
                        let hit = match fp {
                            Footprint::Disc { radius } => {
                                let dx = ((x - qx).abs() - res / 2.0).max(0.0);
                                let dy = ((y - qy).abs() - res / 2.0).max(0.0);
                                dx.hypot(dy) <= radius
                            }
                            Footprint::Rectangle { .. } => {
                                query::intersection_test(&pose, self.shape.as_ref(), &Isometry2::translation(qx, qy), cell_shape.as_ref())
                                    .unwrap_or(true)
                            }
                        };
                        if hit {
                            return true;
                        }
                    }
                }
                false
            }
        }
    }

    /// Cheap bounds `(lower, upper)` on [`CollisionChecker::clearance`] from the distance field.
    pub fn clearance_bounds(&self, x: f64, y: f64, theta: f64) -> (f64, f64) {
        let off = self.footprint.center_offset();
        let (s, c) = theta.sin_cos();
        let Some(d) = self.world.field.at(x + off * c, y + off * s) else {
            return (0.0, 0.0);
        };
        let slack = self.world.field.slack();
        let bound = self.bounds_clearance(x, y, theta);
        (((d - slack) - self.r_out).max(0.0).min(bound), ((d + slack) - self.r_in).max(0.0).min(bound))
    }

    /// Distance from the footprint to the bounds' edges (0 when outside).
    fn bounds_clearance(&self, x: f64, y: f64, theta: f64) -> f64 {
        let b = &self.world.bounds;
        match self.world_aabb(x, y, theta) {
            Some([x0, y0, x1, y1]) => (x0 - b.xmin).min(y0 - b.ymin).min(b.xmax - x1).min(b.ymax - y1).max(0.0),
            None => 0.0,
        }
    }

    /// Exact distance [m] from the footprint at (x, y, theta) to the nearest obstacle or bound
    /// edge; 0 when touching or colliding.
    pub fn clearance(&self, x: f64, y: f64, theta: f64) -> f64 {
        let (_, ub) = self.clearance_bounds(x, y, theta);
        let mut best = self.bounds_clearance(x, y, theta).min(ub);
        if best <= 0.0 {
            return 0.0;
        }
        let pose = self.footprint.center_pose(x, y, theta);
        let center = Point2::new(pose.translation.x, pose.translation.y);
        let reach = ub + self.r_out + self.world.field.slack();
        let window = [center.x - reach, center.y - reach, center.x + reach, center.y + reach];
        match &self.world.geometry {
            Geometry::Scene { shapes, buckets, .. } => {
                buckets.any(window, |i| {
                    let (iso, shape) = &shapes[i];
                    let d = query::distance(&pose, self.shape.as_ref(), iso, shape.as_ref()).unwrap_or(0.0);
                    best = best.min(d);
                    best <= 0.0
                });
            }
            Geometry::Grid { grid, blocked, cell_shape } => {
                let res = grid.resolution;
                let c0 = ((window[0] - grid.origin[0]) / res).floor().max(0.0) as usize;
                let r0 = ((window[1] - grid.origin[1]) / res).floor().max(0.0) as usize;
                let c1 = (((window[2] - grid.origin[0]) / res).floor().max(0.0) as usize).min(grid.width - 1);
                let r1 = (((window[3] - grid.origin[1]) / res).floor().max(0.0) as usize).min(grid.height - 1);
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        if blocked[r * grid.width + c] {
                            let [qx, qy] = grid.cell_center(c, r);
                            let d = query::distance(&pose, self.shape.as_ref(), &Isometry2::translation(qx, qy), cell_shape.as_ref())
                                .unwrap_or(0.0);
                            best = best.min(d);
                        }
                    }
                }
            }
        }
        best.max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Cell, OccupancyGrid};
    use crate::scene::{Bounds, Obstacle, Scene};
    use proptest::prelude::*;

    fn scene() -> Scene {
        Scene {
            bounds: Bounds { xmin: 0.0, xmax: 10.0, ymin: 0.0, ymax: 8.0 },
            obstacles: vec![
                Obstacle::Rect { cx: 3.0, cy: 4.0, w: 2.0, h: 0.3, angle: 0.4 },
                Obstacle::Circle { cx: 7.0, cy: 2.0, r: 0.8 },
                Obstacle::Rect { cx: 6.0, cy: 6.0, w: 1.0, h: 1.0, angle: 0.0 },
            ],
        }
    }

    /// Brute force of the disc rule of FORMAT.md.
    fn disc_valid(s: &Scene, r: f64, x: f64, y: f64) -> bool {
        let b = s.bounds;
        x - r >= b.xmin
            && x + r <= b.xmax
            && y - r >= b.ymin
            && y + r <= b.ymax
            && s.obstacles.iter().all(|o| o.distance_to_point(x, y) > r)
    }

    /// Brute force for a rectangle: every obstacle against the footprint by parry, no field.
    fn rect_valid(s: &Scene, fp: &Footprint, x: f64, y: f64, th: f64) -> bool {
        let b = s.bounds;
        let inside = fp.world_corners(x, y, th).iter().all(|p| b.contains(p.x, p.y));
        let pose = fp.center_pose(x, y, th);
        inside
            && s.obstacles.iter().all(|o| {
                let (iso, sh) = o.shape();
                !query::intersection_test(&pose, fp.shape().as_ref(), &iso, sh.as_ref()).unwrap()
            })
    }

    proptest! {
        #[test]
        fn disc_checker_equals_brute_force(x in -0.5f64..10.5, y in -0.5f64..8.5) {
            let s = scene();
            let w = Arc::new(World::from_scene(&s, Some(0.1)).unwrap());
            let c = CollisionChecker::new(w, Footprint::Disc { radius: 0.25 });
            prop_assert_eq!(c.is_valid(x, y, 0.0), disc_valid(&s, 0.25, x, y));
        }

        #[test]
        fn rect_checker_equals_brute_force(x in -0.5f64..10.5, y in -0.5f64..8.5, th in -4.0f64..4.0) {
            let s = scene();
            let fp = Footprint::Rectangle { length: 0.6, width: 0.3, rear_overhang: 0.1 };
            let w = Arc::new(World::from_scene(&s, Some(0.1)).unwrap());
            let c = CollisionChecker::new(w, fp);
            prop_assert_eq!(c.is_valid(x, y, th), rect_valid(&s, &fp, x, y, th));
        }

        #[test]
        fn grid_disc_checker_equals_brute_force(x in -0.5f64..5.5, y in -0.5f64..5.5, seed in any::<u64>()) {
            let (w, h, res) = (25usize, 25usize, 0.2);
            let mut st = seed;
            let cells: Vec<Cell> = (0..w * h).map(|_| { st = st.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                match st >> 61 { 0 => Cell::Occupied, 1 => Cell::Unknown, _ => Cell::Free } }).collect();
            let grid = OccupancyGrid::new(w, h, res, [0.0, 0.0], cells.clone()).unwrap();
            let world = Arc::new(World::from_grid(grid, true).unwrap());
            let r = 0.25;
            let c = CollisionChecker::new(world, Footprint::Disc { radius: r });
            let mut expect = x - r >= 0.0 && y - r >= 0.0 && x + r <= 5.0 && y + r <= 5.0;
            for row in 0..h { for col in 0..w { if cells[row * w + col] != Cell::Free {
                let (qx, qy) = ((col as f64 + 0.5) * res, (row as f64 + 0.5) * res);
                let dx = ((x - qx).abs() - res / 2.0).max(0.0); let dy = ((y - qy).abs() - res / 2.0).max(0.0);
                if dx.hypot(dy) <= r { expect = false; }
            }}}
            prop_assert_eq!(c.is_valid(x, y, 0.0), expect);
        }

        #[test]
        fn clearance_is_exact_distance(x in 0.3f64..9.7, y in 0.3f64..7.7) {
            let s = scene();
            let w = Arc::new(World::from_scene(&s, Some(0.1)).unwrap());
            let r = 0.25;
            let c = CollisionChecker::new(w, Footprint::Disc { radius: r });
            let b = s.bounds;
            let expect = s.obstacles.iter().map(|o| o.distance_to_point(x, y) - r)
                .chain([x - r - b.xmin, b.xmax - x - r, y - r - b.ymin, b.ymax - y - r])
                .fold(f64::INFINITY, f64::min).max(0.0);
            prop_assert!((c.clearance(x, y, 0.0) - expect).abs() < 1e-9, "{} vs {}", c.clearance(x, y, 0.0), expect);
        }
    }

    #[test]
    fn relief_frees_the_margin_only_inside_its_zone() {
        // a wall x in [2, 2.2]: a disc of 0.3 m at x = 1.75 touches it, the real 0.2 m disc does not
        let s = Scene {
            bounds: Bounds { xmin: 0.0, xmax: 4.0, ymin: 0.0, ymax: 4.0 },
            obstacles: vec![Obstacle::Rect { cx: 2.1, cy: 2.0, w: 0.2, h: 4.0, angle: 0.0 }],
        };
        let w = Arc::new(World::from_scene(&s, Some(0.05)).unwrap());
        let real = Footprint::Disc { radius: 0.2 };
        let full = CollisionChecker::new(w, real.grown(0.1));
        assert!(!full.is_valid(1.75, 2.0, 0.0));
        let relieved = full.clone().with_relief(vec![ReliefZone::growing(1.75, 2.0, real, 0.0, 0.1, 0.5, 2)]);
        assert!(relieved.is_valid(1.75, 2.0, 0.0), "the real footprint at the zone's centre");
        assert!(!relieved.is_valid(1.75, 2.6, 0.0), "beyond the zone, along the same wall: the full margin");
        assert!(!relieved.is_valid(1.85, 2.0, 0.0), "the real footprint still never touches");
        assert!(!relieved.is_valid(1.77, 2.4, 0.0), "the second ring keeps half the margin");
        assert!(relieved.is_valid(1.74, 2.4, 0.0) && !full.is_valid(1.74, 2.4, 0.0));
        let moved = relieved.on_world(full.world().clone());
        assert_eq!(moved.relief(), relieved.relief(), "a new world keeps the relief");
    }
}
