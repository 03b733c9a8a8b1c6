//! The heuristic of Hybrid-A* (Dolgov et al. 2010, as Nav2's Smac planner): the larger of the
//! obstacle-free Reeds-Shepp/Dubins length to the goal, which knows the car's turning radius
//! but not the walls, and the 2-D geodesic distance of the guide grid, which knows the walls but
//! not the car. The curve lengths are kept in a table keyed by the pose's bin, filled on demand
//! (Smac precomputes its table; here only the bins the search visits near the goal are ever
//! computed). Beyond [`CURVE_REACH`] turning radii from the goal the curve adds little over the
//! straight-line distance, which stands in for it there.

use std::collections::HashMap;

use crate::guide::Guide;
use crate::robot::Robot;
use crate::steer;

/// Within how many turning radii of the goal the curve length is computed.
pub const CURVE_REACH: f64 = 10.0;

/// The heuristic of one search.
pub struct Heuristic<'a> {
    robot: &'a Robot,
    goal: (f64, f64, f64),
    guide: Option<Guide>,
    table: HashMap<u64, f32>,
    /// Footprint centre's offset ahead of the rear axle [m]: the guide is a disc's.
    offset: f64,
}

impl<'a> Heuristic<'a> {
    /// The heuristic toward `goal`, with the 2-D distance of `guide` when there is one.
    pub fn new(robot: &'a Robot, goal: (f64, f64, f64), guide: Option<Guide>, offset: f64) -> Self {
        Self { robot, goal, guide, table: HashMap::new(), offset }
    }

    /// The estimate [m] for `pose`, whose search bin is `key`.
    pub fn estimate(&mut self, pose: (f64, f64, f64), key: u64) -> f64 {
        let (dx, dy) = (self.goal.0 - pose.0, self.goal.1 - pose.1);
        let straight = dx.hypot(dy);
        let curve = if straight <= CURVE_REACH * self.robot.min_turning_radius() {
            let (robot, goal) = (self.robot, self.goal);
            *self.table.entry(key).or_insert_with(|| steer::curves(robot, pose, goal).first().map_or(f32::INFINITY, |c| c.length() as f32))
                as f64
        } else {
            straight
        };
        let planar = self.guide.as_ref().map_or(0.0, |g| {
            let (s, c) = pose.2.sin_cos();
            g.cost_to_go_near(pose.0 + self.offset * c, pose.1 + self.offset * s)
        });
        curve.max(planar)
    }
}
