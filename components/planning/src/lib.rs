//! The planning node's logic (no I/O): the planner's dense trajectory as bus
//! [`TrajectoryPoint`]s, goals from the bus as planner goals, and the check that decides a
//! replan: does the rest of the trajectory, from where the robot is, still clear the map?

#![warn(missing_docs)]

pub mod node;
pub mod recovery;
pub mod tree;

use merlin_interfaces::{TrajectoryPoint, VehicleState};
use merlin_planner::{Sample, Trajectory};
use merlin_world::CollisionChecker;

/// The planner's samples as bus points: the steering rate to the next point, and cusps marked
/// at the first point of motion in the new direction.
pub fn to_points(samples: &[Sample]) -> Vec<TrajectoryPoint> {
    let cusps = Trajectory::cusp_indices(samples);
    samples
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let vs = match samples.get(i + 1) {
                Some(n) if n.t > s.t => (n.phi - s.phi) / (n.t - s.t),
                _ => 0.0,
            };
            TrajectoryPoint { t: s.t, x: s.x, y: s.y, theta: s.theta, phi: s.phi, v: s.v, vs, cusp: cusps.contains(&i) }
        })
        .collect()
}

/// Speed [m/s] below which the robot counts as standing (a replan starts only then).
pub const STANDING_SPEED: f64 = 1e-3;

/// Steering authority [rad] the planning node keeps back for the tracker (`--steer-reserve`'s
/// default).
pub const STEER_RESERVE: f64 = 0.05;

/// Clearance [m] the planning node adds to the robot's safety margin (`--extra-margin`'s default).
pub const EXTRA_MARGIN: f64 = 0.05;

/// The state a plan starts from, chosen by stamps rather than by arrival, so that a replay of the
/// same inputs starts from the same state: the first of `states` (oldest first) stamped at or
/// after `trigger_ns` (the goal's, map update's or replan request's stamp), and standing when
/// `standing` is asked. `None`: that state has not arrived yet.
pub fn start_state<'a>(states: impl IntoIterator<Item = &'a VehicleState>, trigger_ns: u64, standing: bool) -> Option<VehicleState> {
    states.into_iter().find(|s| s.header.stamp_ns >= trigger_ns && (!standing || s.v.abs() < STANDING_SPEED)).copied()
}

/// A bus goal as a planner goal (`heading_free`: no heading tolerance).
pub fn goal_of(g: &merlin_interfaces::Goal) -> merlin_planner::Goal {
    merlin_planner::Goal {
        x: g.pose.x,
        y: g.pose.y,
        theta: g.pose.theta,
        pos_tol: g.pos_tol,
        yaw_tol: if g.heading_free { None } else { Some(g.yaw_tol) },
    }
}

/// Index of the point nearest to (x, y) among `points[from..]`, searching forward from `from`
/// and stopping a little after the distance starts growing, so a path that passes the same place
/// twice is not skipped ahead.
pub fn progress(points: &[TrajectoryPoint], from: usize, x: f64, y: f64) -> usize {
    let mut best = (from.min(points.len().saturating_sub(1)), f64::INFINITY);
    let mut worse = 0;
    for (i, p) in points.iter().enumerate().skip(from) {
        let d = (p.x - x).hypot(p.y - y);
        if d < best.1 {
            best = (i, d);
            worse = 0;
        } else {
            worse += 1;
            // 2 m of growing distance past the best: the path has left this place
            if worse > 400 && d > best.1 + 2.0 {
                break;
            }
        }
    }
    best.0
}

/// The first point of `points[from..]` whose footprint collides in `checker`'s world.
pub fn first_collision(checker: &CollisionChecker, points: &[TrajectoryPoint], from: usize) -> Option<usize> {
    points.iter().enumerate().skip(from).find(|(_, p)| !checker.is_valid(p.x, p.y, p.theta)).map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_world::{Bounds, Footprint, Obstacle, Scene, World};
    use std::sync::Arc;

    fn straight(n: usize) -> Vec<Sample> {
        (0..n).map(|i| Sample { t: i as f64 * 0.1, x: i as f64 * 0.1, y: 0.0, theta: 0.0, phi: 0.0, v: 1.0 }).collect()
    }

    #[test]
    fn points_progress_and_collisions() {
        let mut s = straight(50);
        for p in s.iter_mut().skip(30) {
            p.v = -0.5;
        }
        let pts = to_points(&s);
        assert_eq!(pts.iter().filter(|p| p.cusp).count(), 1);
        assert!(pts[30].cusp, "the cusp is the first point of reverse motion");
        assert_eq!(progress(&pts, 0, 2.02, 0.3), 20);
        assert_eq!(progress(&pts, 25, 0.0, 0.0), 25, "never backwards");
        let scene = Scene {
            bounds: Bounds { xmin: -1.0, xmax: 10.0, ymin: -2.0, ymax: 2.0 },
            obstacles: vec![Obstacle::Rect { cx: 4.0, cy: 0.0, w: 0.2, h: 0.2, angle: 0.0 }],
        };
        let checker = CollisionChecker::new(Arc::new(World::from_scene(&scene, Some(0.05)).unwrap()), Footprint::Disc { radius: 0.2 });
        assert_eq!(first_collision(&checker, &pts, 0), Some(37), "3.7 m: the disc touches the box at 3.9 m");
        assert_eq!(first_collision(&checker, &pts[..30], 0), None);
    }

    #[test]
    fn the_start_state_is_chosen_by_stamp() {
        let at = |t: u64, v: f64| VehicleState {
            header: merlin_interfaces::Header { stamp_ns: t, ..Default::default() },
            v,
            ..Default::default()
        };
        let states = [at(10, 0.0), at(20, 0.5), at(30, 0.2), at(40, 0.0)];
        assert_eq!(start_state(&states, 15, false).map(|s| s.header.stamp_ns), Some(20), "the first at or after the trigger");
        assert_eq!(start_state(&states, 20, false).map(|s| s.header.stamp_ns), Some(20));
        assert_eq!(start_state(&states, 15, true).map(|s| s.header.stamp_ns), Some(40), "a replan waits for the robot to stand");
        assert_eq!(start_state(&states, 41, false), None, "not arrived yet");
    }
}
