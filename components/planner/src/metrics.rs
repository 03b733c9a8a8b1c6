//! The paper's criteria and merlin's additions, for one plan and for a set of trials.
//!
//! - `l_t` = L / L_d: driven length over the straight-line start-goal distance.
//! - `c_r`, the relative rate of curvature: the mean absolute curvature along the path divided by
//!   the robot's largest curvature, C_R = (1 / (κ_max · L)) ∫ |κ| ds, κ = tan φ / l; 0 for a
//!   straight path, 1 for one driven at full lock throughout (Bench-MR's normalised curvature
//!   idea, made dimensionless by κ_max).
//! - `a_s`: final deviation, the distance of the end position from the goal position [m].
//! - `d_p`: duration of the trajectory [s], standstill steering included.
//! - `d_s`: time to find the solution [s] (as measured by the caller: CPU time of the planning
//!   thread in `merlin bench`).
//! - `length` [m], `cusps`, `min_clearance` [m] (exact distance from the footprint to the nearest
//!   obstacle or map edge over all trajectory states, for the footprint of the checker passed in:
//!   `merlin` passes the real one, so the safety margin the planner keeps is part of it), `nodes`,
//!   `iterations`.

use merlin_world::CollisionChecker;
use serde::Serialize;

use crate::robot::Robot;
use crate::rrt::PlanStats;
use crate::state::{Goal, State, wrap_angle};
use crate::trajectory::{Sample, Trajectory};

/// Metrics of one plan, in SI units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanMetrics {
    /// L / L_d.
    pub l_t: f64,
    /// Relative rate of curvature (see the module docs).
    pub c_r: f64,
    /// Final position deviation from the goal [m].
    pub a_s: f64,
    /// Final heading deviation from the goal [rad].
    pub a_s_heading: f64,
    /// Duration of the trajectory [s].
    pub d_p: f64,
    /// Time to the returned solution [s].
    pub d_s: f64,
    /// Time to the first solution, before shortcutting [s].
    pub d_s_first: f64,
    /// Driven length [m].
    pub length: f64,
    /// Reversals of the driving direction.
    pub cusps: usize,
    /// Smallest distance from the footprint to an obstacle or the map edge [m].
    pub min_clearance: f64,
    /// Tree nodes.
    pub nodes: usize,
    /// Iterations.
    pub iterations: u64,
}

/// Computes the metrics of `traj` (whose dense states are `samples`); `checker` measures the
/// clearance.
#[allow(clippy::too_many_arguments)]
pub fn plan_metrics(
    traj: &Trajectory,
    samples: &[Sample],
    robot: &Robot,
    checker: &CollisionChecker,
    goal: &Goal,
    stats: &PlanStats,
    d_s: f64,
    d_s_first: f64,
) -> PlanMetrics {
    let start = traj.start;
    let end = samples.last().map_or(start, |s| State::new(s.x, s.y, s.theta, s.phi));
    let airline = (goal.x - start.x).hypot(goal.y - start.y);
    let mut length = 0.0;
    let mut curv = 0.0;
    for w in samples.windows(2) {
        let ds = (w[1].t - w[0].t) * w[1].v.abs();
        let phi = 0.5 * (w[0].phi + w[1].phi);
        length += ds;
        curv += (phi.tan() / robot.wheelbase).abs() * ds;
    }
    let c_r = if length > 0.0 { curv / (robot.max_curvature() * length) } else { 0.0 };
    PlanMetrics {
        l_t: if airline > 0.0 { length / airline } else { f64::NAN },
        c_r,
        a_s: (end.x - goal.x).hypot(end.y - goal.y),
        a_s_heading: wrap_angle(end.theta - goal.theta).abs(),
        d_p: traj.duration(),
        d_s,
        d_s_first,
        length,
        cusps: Trajectory::cusp_indices(samples).len(),
        min_clearance: min_clearance(samples, checker),
        nodes: stats.nodes,
        iterations: stats.iterations,
    }
}

/// Exact smallest clearance over `samples`: cheap bounds for all, the exact distance only where
/// the lower bound can beat the best upper bound.
pub fn min_clearance(samples: &[Sample], checker: &CollisionChecker) -> f64 {
    let bounds: Vec<(f64, f64)> = samples.iter().map(|s| checker.clearance_bounds(s.x, s.y, s.theta)).collect();
    let ub = bounds.iter().map(|b| b.1).fold(f64::INFINITY, f64::min);
    let mut best = ub;
    for (s, b) in samples.iter().zip(&bounds) {
        if b.0 <= best {
            best = best.min(checker.clearance(s.x, s.y, s.theta));
        }
    }
    best
}
