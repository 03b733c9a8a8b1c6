//! The approach: a trajectory that ends anywhere in the goal region is made to end on the goal
//! pose itself where it can be. A robot told to stand on a pose needs a plan that ends there; the
//! region stays what the search aims for (a generous region is found fast). From states of the
//! trajectory near its end (every [`CUT_SPACING`] of driving, as far back as `back` metres) the
//! shortest Reeds-Shepp/Dubins curves to the exact pose (driven inside the control space, as the
//! connection's) replace the rest, preferably ending with a straight of `straight` metres into the
//! pose (a full-lock arc that ends on the pose leaves the tracker's heading lag where the robot
//! stops); of those whose every δt state is free and whose end is the pose, the cheapest whole
//! trajectory (duration plus the cusp penalty, plus [`NO_STRAIGHT_COST`] without the straight,
//! its share for a shorter one) is kept.
//! Where none is, the trajectory is kept as it came, still ending in the goal region.

use std::time::{Duration, Instant};

use crate::config::Finish;
use crate::rrt::{PlanStats, Planner};
use crate::shortcut::{cost, split};
use crate::state::{Goal, State, wrap_angle};
use crate::steer;
use crate::trajectory::{EdgeOrigin, Sample, Trajectory};

/// Driving between two cuts tried [m].
pub const CUT_SPACING: f64 = 0.1;

/// What ending without the final straight costs in choosing among the curves [s of driving]:
/// a straight-ended curve up to this much longer is taken first; a shorter straight costs its
/// share of it.
pub const NO_STRAIGHT_COST: f64 = 10.0;

/// The final straights tried, as shares of `straight`: the whole where there is room, shorter
/// where there is not.
const STRAIGHTS: [f64; 3] = [1.0, 2.0 / 3.0, 1.0 / 3.0];

/// The most wall-clock time the approach takes after the search [s]: the cuts nearest the end
/// come first, and those not reached by then are not tried.
pub const BUDGET: f64 = 0.2;

/// How near the end must come to the pose to count as on it: position [m], heading [rad]. The
/// curves are driven analytically, so this only absorbs rounding.
pub const ON_POSE: (f64, f64) = (1e-3, 1e-3);

/// The pose a plan for `goal` should end on, given that `end` is where it ends now: the goal's,
/// with `end`'s heading when any heading will do.
pub fn target(goal: &Goal, end: &State) -> (f64, f64, f64) {
    (goal.x, goal.y, if goal.yaw_tol.is_some() { goal.theta } else { end.theta })
}

/// Whether `s` stands on `pose` (within [`ON_POSE`]).
pub fn on_pose(s: &State, pose: (f64, f64, f64)) -> bool {
    (s.x - pose.0).hypot(s.y - pose.1) <= ON_POSE.0 && wrap_angle(s.theta - pose.2).abs() <= ON_POSE.1
}

/// `traj` ending on the goal pose where a cut within `cfg.back` metres of its end reaches it;
/// `traj` unchanged otherwise (and when it is empty: the robot already stands in the region).
pub fn run(planner: &Planner, goal: &Goal, traj: Trajectory, cfg: Finish, stats: &mut PlanStats) -> Trajectory {
    let robot = planner.robot();
    let samples = traj.samples(robot, planner.config().dt);
    let end = samples.last().map_or(traj.start, |s| State::new(s.x, s.y, s.theta, s.phi));
    let pose = target(goal, &end);
    // an exact pose the footprint does not fit (a heading-free goal at the end's heading) is
    // never reached: nothing to try
    if traj.edges.is_empty() || !planner.checker().is_valid(pose.0, pose.1, pose.2) {
        return traj;
    }
    let deadline = Instant::now() + Duration::from_secs_f64(BUDGET);
    // a trajectory already on the pose is kept when it ends with the whole straight, and is the
    // one to beat otherwise
    let mut best: Option<(f64, Trajectory)> = None;
    let lacking = |straight: f64| if cfg.straight > 0.0 { NO_STRAIGHT_COST * (1.0 - (straight / cfg.straight).min(1.0)) } else { 0.0 };
    if on_pose(&end, pose) {
        stats.finished = true;
        let straight = final_straight(&samples, cfg.straight);
        if straight >= cfg.straight - 1e-6 {
            return traj;
        }
        best = Some((cost(&traj, cfg.cusp_penalty) + lacking(straight), traj.clone()));
    }
    // with the final straight, the curves go to a pose that far before the goal's (behind it
    // driving forward, ahead of it reversing)
    let dirs: &[f64] = if cfg.straight <= 0.0 {
        &[]
    } else if robot.reverse {
        &[1.0, -1.0]
    } else {
        &[1.0]
    };
    let (sin, cos) = pose.2.sin_cos();
    for t in cut_times(&traj, &samples, cfg.back) {
        if Instant::now() >= deadline {
            break;
        }
        let (prefix, from, _) = split(&traj, t, planner);
        // the cut lies between two checked states: check it too
        stats.collision_checks += 1;
        if !planner.checker().is_valid(from.x, from.y, from.theta) {
            continue;
        }
        // each curve with the straight it ends with
        let mut curves: Vec<(f64, steer::Curve)> = Vec::new();
        for &dir in dirs {
            for length in STRAIGHTS.map(|f| f * cfg.straight) {
                let before = (pose.0 - dir * length * cos, pose.1 - dir * length * sin, pose.2);
                for mut curve in steer::curves(robot, steer::pose(&from), before).into_iter().take(2) {
                    curve.segments.push((steer::Turn::Straight, dir * length / curve.rho));
                    curves.push((length, curve));
                }
            }
        }
        for curve in steer::curves(robot, steer::pose(&from), pose).into_iter().take(2) {
            let last =
                curve.segments.last().map_or(0.0, |&(turn, l)| if turn == steer::Turn::Straight { l.abs() * curve.rho } else { 0.0 });
            curves.push((last, curve));
        }
        for (straight, curve) in curves {
            let tail = steer::curve_edges(&curve, from.phi, None, robot, planner.config().control_space, EdgeOrigin::Connection);
            let mut edges = prefix.clone();
            edges.extend(tail.iter().copied());
            let cand = Trajectory { start: traj.start, edges };
            let key = cost(&cand, cfg.cusp_penalty) + lacking(straight);
            if best.as_ref().is_some_and(|b| key >= b.0) {
                continue;
            }
            if let Some(e) = planner.edges_valid(&from, &tail, stats)
                && on_pose(&e, pose)
            {
                best = Some((key, cand));
            }
        }
    }
    match best {
        Some((_, t)) => {
            stats.finished = true;
            t
        }
        None => traj,
    }
}

/// How many metres (up to `most`) at the end of the trajectory of `samples` are driven straight
/// (φ = 0).
fn final_straight(samples: &[Sample], most: f64) -> f64 {
    let mut driven = 0.0;
    for w in samples.windows(2).rev() {
        if w[0].phi.abs() > 1e-9 || w[1].phi.abs() > 1e-9 || driven >= most {
            break;
        }
        driven += (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
    }
    driven.min(most)
}

/// The times of the cuts of `traj` (its `samples`): the end, then every [`CUT_SPACING`] of
/// driving back from it, as far as `back` metres.
fn cut_times(traj: &Trajectory, samples: &[Sample], back: f64) -> Vec<f64> {
    let mut out = vec![traj.duration()];
    let (mut driven, mut next) = (0.0, CUT_SPACING);
    for w in samples.windows(2).rev() {
        driven += (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
        if driven > back + 1e-9 {
            break;
        }
        if driven >= next {
            out.push(w[0].t);
            next += CUT_SPACING;
        }
    }
    out
}
