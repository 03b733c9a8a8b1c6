//! Feasibility-preserving shortcutting: replace the part of a trajectory between two random
//! states by a Reeds-Shepp/Dubins curve (driven inside the control space, see [`crate::steer`])
//! when that is collision-free and cheaper. The whole candidate is re-checked before it is
//! accepted, so the result is as valid as the input.

use std::time::Instant;

use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use crate::config::Shortcut;
use crate::control::Control;
use crate::rrt::{PlanStats, Planner};
use crate::state::{Goal, State};
use crate::steer;
use crate::trajectory::{Edge, EdgeOrigin, Trajectory, run_edge};

/// Cost of a trajectory: its duration plus `cusp_penalty` per cusp.
pub fn cost(t: &Trajectory, cusp_penalty: f64) -> f64 {
    t.duration() + cusp_penalty * edge_cusps(&t.edges) as f64
}

/// Number of driving-direction reversals between edges (standstill edges do not count).
pub fn edge_cusps(edges: &[Edge]) -> usize {
    let mut dir = 0.0f64;
    let mut n = 0;
    for e in edges {
        let v = e.control.speed();
        if v != 0.0 {
            if dir != 0.0 && v.signum() != dir {
                n += 1;
            }
            dir = v.signum();
        }
    }
    n
}

/// Runs `cfg.iterations` shortcut attempts on `traj` (fewer if `deadline` passes).
pub fn run(
    planner: &Planner,
    goal: &Goal,
    traj: Trajectory,
    cfg: Shortcut,
    rng: &mut ChaCha8Rng,
    deadline: Instant,
    stats: &mut PlanStats,
) -> Trajectory {
    let robot = planner.robot();
    let space = planner.config().control_space;
    let dt = planner.config().dt;
    let mut traj = traj;
    let mut current = cost(&traj, cfg.cusp_penalty);
    for it in 0..cfg.iterations {
        if it.is_multiple_of(8) && Instant::now() >= deadline {
            break;
        }
        let total = traj.duration();
        if total <= 2.0 * dt {
            break;
        }
        let (a, b) = (rng.random_range(0.0..total), rng.random_range(0.0..total));
        let (t1, t2) = (a.min(b), a.max(b));
        if t2 - t1 < 2.0 * dt {
            continue;
        }
        let (prefix, s1, _) = split(&traj, t1, planner);
        // the cut state lies between two checked states of the old trajectory: check it too, so
        // that every state of the result has been checked
        stats.collision_checks += 1;
        if !planner.checker().is_valid(s1.x, s1.y, s1.theta) {
            continue;
        }
        let (_, s2, suffix) = split(&traj, t2, planner);
        for curve in steer::curves(robot, steer::pose(&s1), steer::pose(&s2)).iter().take(2) {
            let mid = steer::curve_edges(curve, s1.phi, Some(s2.phi), robot, space, EdgeOrigin::Shortcut);
            let mut edges = prefix.clone();
            edges.extend(mid.iter().copied());
            edges.extend(suffix.iter().copied());
            let cand = Trajectory { start: traj.start, edges };
            let c = cost(&cand, cfg.cusp_penalty);
            if c >= current - 1e-6 {
                continue;
            }
            // the prefix is unchanged; check the new middle, then the suffix from where the
            // middle really ends (within rounding of s2)
            let Some(joint) = planner.edges_valid(&s1, &mid, stats) else {
                continue;
            };
            if let Some(end) = planner.edges_valid(&joint, &suffix, stats)
                && goal.contains(&end)
            {
                traj = cand;
                current = c;
                stats.shortcuts_accepted += 1;
                break;
            }
        }
    }
    traj
}

/// Splits `traj` at time `t`: the edges before, the state there, and the edges after. The cut
/// of an R_CR edge is moved past its servo stage, so that both halves replay exactly.
pub(crate) fn split(traj: &Trajectory, t: f64, planner: &Planner) -> (Vec<Edge>, State, Vec<Edge>) {
    let robot = planner.robot();
    let dt = planner.config().dt;
    let mut s = traj.start;
    let mut acc = 0.0;
    for (i, e) in traj.edges.iter().enumerate() {
        if acc + e.duration > t {
            let mut tau = t - acc;
            if let Control::Rcr { steer, .. } = e.control
                && !crate::control::same_angle(steer, s.phi)
            {
                tau = tau.max(robot.servo_time.min(e.duration));
            }
            let head = Edge { duration: tau, ..*e };
            let tail = Edge { duration: e.duration - tau, ..*e };
            let mid = run_edge(s, &head, robot, dt);
            let mut before = traj.edges[..i].to_vec();
            if head.duration > 0.0 {
                before.push(head);
            }
            let mut after = Vec::with_capacity(traj.edges.len() - i);
            if tail.duration > 0.0 {
                after.push(tail);
            }
            after.extend(traj.edges[i + 1..].iter().copied());
            return (before, mid, after);
        }
        s = run_edge(s, e, robot, dt);
        acc += e.duration;
    }
    (traj.edges.clone(), s, Vec::new())
}
